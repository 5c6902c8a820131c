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
  :func:`gpd_viz.collision.self_collision_pairs`, at every ``SELF_STRIDE``-th waypoint
  (the wrist's sphere pairs are always near each other, so this term is the costliest;
  on smooth trajectories the self distance changes slowly along the path).

At a path's pinned start and goal the overlap that is already there under the spheres (though pybullet
passes the end) is allowed, fading to none along the first and last tenth of the path: every distance
above is ``d + a`` with the allowance ``a`` of :meth:`gpd_viz.collision.SphereChecker.path_allowance`
(for a swept segment, the larger of its two ends'). No update can remove an overlap at a pinned end.

Broad phases keep this fast without changing a value: a term is evaluated only where
a lower bound on its distance (each link's anchor sphere, :class:`gpd_viz.robot.Robot`)
allows it to be non-zero, so most sphere/obstacle points and sphere pairs are skipped.

Two implementations compute the same values. :func:`guide_costs` and
:func:`guide_costs_and_collisions` are eager PyTorch, differentiable by autograd, on any
device: the reference. :func:`guide_costs_and_gradient`, which the planner calls, returns
the costs with their gradient; on the CPU it runs the compiled kernel of
:mod:`gpd_viz.kernel.guide` (an autograd graph of a few hundred small ops is slow on a CPU),
elsewhere the reference and autograd.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from .choices import Choice
from .collision import BROAD_SLACK, SphereChecker
from .geometry import signed_distance
from .kernel import guide as guide_kernel
from .robot import READY, Robot
from .scene import Box, JointGoal, Scene


class GuideKind(Choice):
    """Which volume a guide penalises."""

    INTERSECTION = "intersection"  # the robot's spheres at the waypoints
    SWEPT = "swept"  # the spheres swept between consecutive waypoints


class Preset(Choice):
    """The named guide ensembles of :data:`PRESETS`."""

    ONE_GUIDE = "1g"
    SEVEN_GUIDES = "7g"


@dataclass(frozen=True)
class Guide:
    """One guide of an ensemble: which cost, its parameters and its scale schedule."""

    name: str
    kind: GuideKind  # a plain string is parsed
    clearance: float  # m: sphere inflation (intersection) or expansion (swept)
    scale: float = 1.0  # lambda: step size of the normalised gradient, in normalised units
    start_step: int | None = None  # guidance is applied for diffusion steps t <= start_step (None: all)
    limit_weight: float = 1.0
    self_weight: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", GuideKind.parse(self.kind, f"guide {self.name!r}: kind"))
        if self.clearance < 0 or self.scale < 0:
            raise ValueError(f"guide {self.name!r}: clearance and scale must be >= 0")

    def weight(self, t: int) -> float:
        """Guidance scale at diffusion step t (T..1): zero before ``start_step``."""
        return 0.0 if self.start_step is not None and t > self.start_step else self.scale


# The paper's GPD-7G: 3 intersection-volume and 4 swept-volume guides, differently
# parameterised, run on the same batch; GPD-1G is one well-tuned guide.
PRESETS: dict[str, tuple[Guide, ...]] = {  # keyed by Preset (a str: PRESETS["1g"] works)
    # lambda = 0.05 per step: the best of the scales tried with the shipped prior (docs: results, "Tuning").
    Preset.ONE_GUIDE: (Guide("swept-3cm", GuideKind.SWEPT, 0.03, scale=0.05),),
    Preset.SEVEN_GUIDES: (
        Guide("volume-1cm", GuideKind.INTERSECTION, 0.01, scale=0.075),
        Guide("volume-3cm", GuideKind.INTERSECTION, 0.03, scale=0.1),
        Guide("volume-5cm-late", GuideKind.INTERSECTION, 0.05, scale=0.125, start_step=32),
        Guide("swept-1cm", GuideKind.SWEPT, 0.01, scale=0.075),
        Guide("swept-3cm", GuideKind.SWEPT, 0.03, scale=0.1),
        Guide("swept-5cm", GuideKind.SWEPT, 0.05, scale=0.125),
        Guide("swept-3cm-late", GuideKind.SWEPT, 0.03, scale=0.2, start_step=24),
    ),
}


SELF_CLEARANCE = 0.01  # m: the self term penalises sphere pairs closer than this
SELF_STRIDE = 5  # the self term looks at waypoints 0, 5, 10, ...: 5x cheaper than every waypoint
LIMIT_MARGIN = 0.02  # rad: the limit term starts this far inside the joint limits


def _per_guide(values: list[float], like: torch.Tensor) -> torch.Tensor:
    return torch.tensor(values, dtype=like.dtype, device=like.device)


def guide_costs(checker: SphereChecker, guides: tuple[Guide, ...], q: torch.Tensor) -> dict[str, torch.Tensor]:
    """Costs of trajectories q (G, N, H, 7) under guide g for batch g: terms (G, N) and their sum ``total``."""
    return _costs(checker, guides, q, with_collisions=False)[0]


def guide_costs_and_collisions(
    checker: SphereChecker, guides: tuple[Guide, ...], q: torch.Tensor
) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
    """:func:`guide_costs` and, from the same forward kinematics, which trajectories collide: (G, N) bool,
    some waypoint's sphere overlapping an obstacle beyond the pinned ends' allowance
    (:meth:`SphereChecker.obstacle_hits` with :meth:`SphereChecker.path_allowance`; no gradient)."""
    return _costs(checker, guides, q, with_collisions=True)


def guide_costs_and_gradient(
    checker: SphereChecker, guides: tuple[Guide, ...], q: torch.Tensor, with_grad: bool = True
) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor | None]:
    """The terms of :func:`guide_costs_and_collisions`, the colliding flags (G, N) and, with ``with_grad``,
    the gradient of each trajectory's total cost with respect to its waypoints, d total / d q (G, N, H, 7).
    Nothing is differentiable: the gradient is computed, not recorded."""
    _check_shape(guides, q, checker.robot.dof)
    if q.device.type != "cpu":
        return reference_costs_and_gradient(checker, guides, q, with_grad)
    settings = guide_kernel.GuideSettings(
        with_grad=with_grad,
        margin=float(checker.margin),
        self_clearance=SELF_CLEARANCE,
        self_stride=SELF_STRIDE,
        limit_margin=LIMIT_MARGIN,
        broad_slack=BROAD_SLACK,
    )
    pin = checker.pin_weights(q.shape[2])
    return guide_kernel.run(checker.robot.kernel_robot, checker.kernel_checker, guides, q, pin, settings)


def reference_costs_and_gradient(
    checker: SphereChecker, guides: tuple[Guide, ...], q: torch.Tensor, with_grad: bool = True
) -> tuple[dict[str, torch.Tensor], torch.Tensor, torch.Tensor | None]:
    """:func:`guide_costs_and_gradient` by the eager implementation and autograd, on any device."""
    q = q.detach().requires_grad_(with_grad)
    with torch.set_grad_enabled(with_grad):
        terms, colliding = _costs(checker, guides, q, with_collisions=True)
        grad = torch.autograd.grad(terms["total"].sum(), q)[0] if with_grad else None
    return {k: v.detach() for k, v in terms.items()}, colliding, grad


def warm_up() -> None:
    """Compile the CPU kernel, or load it from Numba's disk cache (compiling takes tens of seconds, loading
    under one). A server calls this at start-up so that the first run does not wait."""
    scene = Scene(
        "warm-up", (Box("box", (0.5, 0.0, 0.5), (0.0, 0.0, 0.0, 1.0), (0.1, 0.1, 0.1)),), READY, JointGoal(READY)
    )
    q = torch.tensor(READY).expand(1, 1, 2, len(READY))
    guide_costs_and_gradient(SphereChecker(scene, Robot()), PRESETS["1g"], q)


def _check_shape(guides: tuple[Guide, ...], q: torch.Tensor, dof: int) -> None:
    if q.ndim != 4 or q.shape[0] != len(guides) or q.shape[-1] != dof:
        raise ValueError(
            f"expected q of shape ({len(guides)}, N, H, {dof}) for {len(guides)} guides, got {tuple(q.shape)}"
        )


def _penetration(
    shapes,
    points: torch.Tensor,
    reach: torch.Tensor,
    clearance: torch.Tensor,
    candidates: torch.Tensor,
    allowance: torch.Tensor,
) -> torch.Tensor:
    """sum_{h, s, o} relu(clearance - (d_o(points) + allowance - reach))^2 per (guide, sample), evaluated
    only where ``candidates`` holds: the broad phase guarantees every other term is 0.

    points (Gk, N, H', S, 3); reach, clearance and candidates broadcast to (Gk, N, H', S); allowance
    (H', S, O).
    """
    shape = candidates.shape
    index = candidates.flatten().nonzero()[:, 0]  # the few points near an obstacle
    d = signed_distance(shapes, points.reshape(-1, 3)[index]) - reach.expand(shape).reshape(-1)[index, None]
    d = d + allowance.reshape(-1, allowance.shape[-1])[index % (shape[2] * shape[3])]
    depth = (clearance.expand(shape).reshape(-1)[index, None] - d).clamp_min(0).square().sum(-1)
    per_sample = shape[2] * shape[3]
    return points.new_zeros(shape[0] * shape[1]).index_add(0, index // per_sample, depth).view(shape[:2])


def _costs(
    checker: SphereChecker, guides: tuple[Guide, ...], q: torch.Tensor, with_collisions: bool
) -> tuple[dict[str, torch.Tensor], torch.Tensor | None]:
    """The terms and, with ``with_collisions``, the colliding flags (compiled twin: :mod:`gpd_viz.kernel.guide`)."""
    _check_shape(guides, q, checker.robot.dof)
    robot = checker.robot
    g, n = q.shape[:2]
    spheres = robot.spheres(q)  # (G, N, H, S, 3): the obstacle spheres, then the self set
    centers, radii = spheres[..., : len(checker.radii), :], checker.radii
    clearance = _per_guide([gd.clearance for gd in guides], q)[:, None, None, None]  # (G, 1, 1, 1)
    inter = [k for k, gd in enumerate(guides) if gd.kind == GuideKind.INTERSECTION]
    sweep = [k for k, gd in enumerate(guides) if gd.kind == GuideKind.SWEPT]

    terms: dict[str, torch.Tensor] = {}
    collision = q.new_zeros(g, n)
    colliding = None
    if checker.shapes.count:
        bound = checker.distance_bound(centers)  # (G, N, H, So) <= d(x_hs)
        allowance = checker.path_allowance(q.shape[2]).to(q.dtype)  # (H, So, O) >= 0: bounds stay bounds
        if inter:  # at the waypoints
            candidates = bound[inter] - radii < clearance[inter]
            depth = _penetration(checker.shapes, centers[inter], radii, clearance[inter], candidates, allowance)
            collision = collision.index_put((_index(inter, q),), depth)
        if sweep:  # around segment midpoints, radius grown by half the segment
            c = centers[sweep]
            mid = (c[:, :, 1:] + c[:, :, :-1]) / 2
            half = (c[:, :, 1:] - c[:, :, :-1]).norm(dim=-1) / 2  # (Gs, N, H-1, S)
            # d(mid) >= min(d(x_h), d(x_h+1)) - half: d is 1-Lipschitz and mid is half away from either end.
            ends = torch.minimum(bound[sweep][:, :, 1:], bound[sweep][:, :, :-1])
            candidates = ends - 2 * half - radii < clearance[sweep]
            segment = torch.maximum(allowance[1:], allowance[:-1])
            depth = _penetration(checker.shapes, mid, radii + half, clearance[sweep], candidates, segment)
            collision = collision.index_put((_index(sweep, q),), depth)
        if with_collisions:
            colliding = checker.obstacle_hits(centers.detach(), bound, allowance).any(-1)
    elif with_collisions:
        colliding = torch.zeros((g, n), dtype=torch.bool, device=q.device)
    terms["collision"] = collision
    over = (q - robot.upper + LIMIT_MARGIN).clamp_min(0) + (robot.lower + LIMIT_MARGIN - q).clamp_min(0)
    terms["limits"] = over.square().sum((-2, -1)) * _per_guide([gd.limit_weight for gd in guides], q)[:, None]
    sub = spheres[:, :, ::SELF_STRIDE]
    config, pair = checker.close_self_pairs(sub, SELF_CLEARANCE)  # (K,): every other term is 0
    gap = checker.self_gap(sub, config, pair)  # again, now with the gradient, on the few close pairs
    depth = q.new_zeros(g * n).index_add(0, config // sub.shape[2], (SELF_CLEARANCE - gap).clamp_min(0).square())
    terms["self"] = depth.view(g, n) * _per_guide([gd.self_weight for gd in guides], q)[:, None]
    terms["total"] = terms["collision"] + terms["limits"] + terms["self"]
    return terms, colliding


def _index(rows: list[int], like: torch.Tensor) -> torch.Tensor:
    return torch.tensor(rows, dtype=torch.long, device=like.device)
