"""Guide costs: differentiable, batched over guides x samples x waypoints.

Every cost maps decoded trajectories ``q (G, N, H, 7)`` to ``(G, N)``; guide ``g``
uses its own parameters (clearance, expansion), so one forward kinematics pass
serves all guides of a GPD-nG run.

- **Intersection volume**: each robot sphere inflated by the guide's clearance
  ``c``, against the obstacles' exact signed distances ``d``:
  ``J = sum_{h, s, o} relu(c - (d(x_hs) - r_s))^2``, the squared depth of the
  overlap, which grows like the intersection volume for shallow contacts.
- **Swept volume**: between consecutive waypoints a sphere sweeps a capsule; the
  ball around the segment's midpoint with radius ``r + |x_{h+1} - x_h| / 2``
  contains it, so ``J = sum relu(e - (d(m) - r - |dx| / 2))^2`` with expansion
  ``e`` penalises every motion whose swept volume may touch an obstacle, even when
  both waypoints are clear (the "tunnelling" that waypoint costs miss).
- **Joint limits**: ``sum relu(q - upper + m)^2 + relu(lower + m - q)^2``.
- **Self-collision**: ``sum relu(m - d_self)^2`` over the sphere pairs of
  :func:`gpd_viz.collision.self_collision_pairs`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .collision import SphereChecker
from .geometry import signed_distance


@dataclass(frozen=True)
class Guide:
    """One guide of an ensemble: which cost, its parameters and its scale schedule."""

    name: str
    kind: str  # "intersection" or "swept"
    clearance: float  # m: sphere inflation (intersection) or expansion (swept)
    scale: float = 1.0  # lambda: step size of the normalised gradient, in normalised units
    start_step: int | None = None  # guidance is applied for diffusion steps t <= start_step (None: all)
    limit_weight: float = 1.0
    self_weight: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in ("intersection", "swept"):
            raise ValueError(f"guide {self.name!r}: kind must be 'intersection' or 'swept', got {self.kind!r}")
        if self.clearance < 0 or self.scale < 0:
            raise ValueError(f"guide {self.name!r}: clearance and scale must be >= 0")

    def weight(self, t: int) -> float:
        """Guidance scale at diffusion step t (T..1): zero before ``start_step``."""
        return 0.0 if self.start_step is not None and t > self.start_step else self.scale


# The paper's GPD-7G: 3 intersection-volume and 4 swept-volume guides, differently
# parameterised, run on the same batch; GPD-1G is one well-tuned guide.
PRESETS: dict[str, tuple[Guide, ...]] = {
    "1g": (Guide("swept-3cm", "swept", 0.03, scale=0.4),),
    "7g": (
        Guide("volume-1cm", "intersection", 0.01, scale=0.3),
        Guide("volume-3cm", "intersection", 0.03, scale=0.4),
        Guide("volume-5cm-late", "intersection", 0.05, scale=0.5, start_step=32),
        Guide("swept-1cm", "swept", 0.01, scale=0.3),
        Guide("swept-3cm", "swept", 0.03, scale=0.4),
        Guide("swept-5cm", "swept", 0.05, scale=0.5),
        Guide("swept-3cm-late", "swept", 0.03, scale=0.8, start_step=24),
    ),
}


def _per_guide(values: list[float], like: torch.Tensor) -> torch.Tensor:
    return torch.tensor(values, dtype=like.dtype, device=like.device)


def guide_costs(checker: SphereChecker, guides: tuple[Guide, ...], q: torch.Tensor) -> dict[str, torch.Tensor]:
    """Costs of trajectories q (G, N, H, 7) under guide g for batch g: terms (G, N) and their sum ``total``."""
    if q.ndim != 4 or q.shape[0] != len(guides) or q.shape[-1] != 7:
        raise ValueError(f"expected q of shape ({len(guides)}, N, H, 7) for {len(guides)} guides, got {tuple(q.shape)}")
    robot = checker.robot
    centers = robot.spheres(q)  # (G, N, H, S, 3)
    radii = robot.sphere_radii
    clearance = _per_guide([g.clearance for g in guides], q)[:, None, None, None, None]  # (G, 1, 1, 1, 1)
    swept = torch.tensor([g.kind == "swept" for g in guides], device=q.device)

    terms: dict[str, torch.Tensor] = {}
    collision = q.new_zeros(q.shape[:2])
    if checker.shapes.count:
        inter = (~swept).nonzero()[:, 0]
        if len(inter):  # at the waypoints
            d = signed_distance(checker.shapes, centers[inter]) - radii[:, None]  # (Gi, N, H, S, O)
            collision = collision.index_put((inter,), (clearance[inter] - d).clamp_min(0).square().sum((-3, -2, -1)))
        sweep = swept.nonzero()[:, 0]
        if len(sweep):  # around segment midpoints, radius grown by half the segment
            c = centers[sweep]
            mid = (c[:, :, 1:] + c[:, :, :-1]) / 2
            half = (c[:, :, 1:] - c[:, :, :-1]).norm(dim=-1) / 2  # (Gs, N, H-1, S)
            ds = signed_distance(checker.shapes, mid) - (radii + half)[..., None]
            collision = collision.index_put((sweep,), (clearance[sweep] - ds).clamp_min(0).square().sum((-3, -2, -1)))
    terms["collision"] = collision
    margin = 0.02
    over = (q - robot.upper + margin).clamp_min(0) + (robot.lower + margin - q).clamp_min(0)
    terms["limits"] = over.square().sum((-2, -1)) * _per_guide([g.limit_weight for g in guides], q)[:, None]
    i, j = checker.self_pairs
    gap = (centers[..., i, :] - centers[..., j, :]).norm(dim=-1) - radii[i] - radii[j]
    terms["self"] = (0.01 - gap).clamp_min(0).square().sum((-2, -1)) * _per_guide(
        [g.self_weight for g in guides], q)[:, None]
    terms["total"] = terms["collision"] + terms["limits"] + terms["self"]
    return terms
