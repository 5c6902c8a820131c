"""Guided sampling (GPD): the prior's reverse steps shifted by each guide's cost gradient.

G guides x N samples run as one batch ``x (G, N, 7, L)`` in normalised space.
At every step, for each guide g and its own samples:

    q        = decode(denormalise(x_t))               (G, N, H, 7); polynomial: alpha @ B
    grad     = d J_g(q) / d x_t                        through decode: grad_q J @ B^T (the B^T
                                                       preconditioning moves the whole "string")
    update   = -lambda_g(t) * grad / |grad|            per sample, so every guide's step has
                                                       the same size whatever its cost's scale
    x_{t-1}  = mean_theta(x_t, t) + update + sigma_t z,   ends fixed to start and goal.

:func:`guided_steps` yields one :class:`Step` per diffusion step (T + 1 records:
the state x_t at t = T .. 1 with the cost and gradient that moved it, then the
final sample at t = 0). Sinks (benchmark, app, recorder) consume the stream; the
sampler imports none of them.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator

import torch

from .. import bernstein
from ..collision import SphereChecker
from ..costs import Guide, GuideKind, guide_costs_and_gradient
from .dataset import Normalisation
from .denoiser import Space, TemporalUNet
from .prior import denoise_step, fix_endpoints
from .schedule import Schedule


class SamplerError(RuntimeError):
    """Non-finite values appeared during sampling."""


class Step:
    """One record of the stream: the state at step t and what the guides made of it.

    The costs of an unguided step are computed when a sink first reads them (``cost``, ``terms``,
    ``colliding``), so a sink that keeps only the last steps pays for no others.
    """

    def __init__(
        self,
        t: int,
        x: torch.Tensor,
        q: torch.Tensor,
        grad: torch.Tensor,
        update: torch.Tensor,
        evaluate: Callable[[], tuple[dict[str, torch.Tensor], torch.Tensor]],
        space: Space,
    ):
        self.t = t  # T .. 0; the record at t holds the state x_t
        self.space = space  # the model's: what x holds
        self.x = x  # (G, N, 7, L) radians: control points (polynomial) or waypoints (waypoint)
        self.q = q  # (G, N, H, 7) decoded waypoints
        self.grad = grad  # (G, N, 7, L) d cost / d x in radians (zero at t = 0 and without guidance)
        self.update = update  # (G, N, 7, L) the guidance step applied to the mean, radians
        self._evaluate = evaluate
        self._costs: tuple[dict[str, torch.Tensor], torch.Tensor] | None = None

    def _evaluated(self) -> tuple[dict[str, torch.Tensor], torch.Tensor]:
        if self._costs is None:
            self._costs = self._evaluate()
        return self._costs

    @property
    def terms(self) -> dict[str, torch.Tensor]:
        """(G, N) cost terms: collision, limits, self, and their sum total."""
        return self._evaluated()[0]

    @property
    def cost(self) -> torch.Tensor:
        """(G, N) each guide's total cost on its samples."""
        return self.terms["total"]

    @property
    def colliding(self) -> torch.Tensor:
        """(G, N) bool: some waypoint in collision under the sphere model."""
        return self._evaluated()[1]


def decode(x: torch.Tensor, space: Space | str, horizon: int = bernstein.HORIZON) -> torch.Tensor:
    """(..., 7, L) radians -> (..., H, 7) waypoints."""
    q = bernstein.decode(x, horizon) if space == Space.POLYNOMIAL else x
    return q.transpose(-1, -2)


def decode_gradient(grad_q: torch.Tensor, space: Space | str, length: int) -> torch.Tensor:
    """The chain rule through :func:`decode`: d J / d q (..., H, 7) -> d J / d x (..., 7, L).

    For control points q = (alpha B)^T, so d J / d alpha = (d J / d q)^T B^T: the B^T preconditioning.
    """
    grad = grad_q.transpose(-1, -2)
    if space != Space.POLYNOMIAL:
        return grad
    return grad @ bernstein.basis(length - 1, grad.shape[-1], grad.dtype, grad.device).T


def guided_steps(
    model: TemporalUNet,
    schedule: Schedule,
    normalisation: Normalisation,
    checker: SphereChecker,
    guides: tuple[Guide, ...],
    n: int,
    start,
    goal,
    generator: torch.Generator | None = None,
    guidance: bool = True,
    late_updates: int = 1,
    refine_steps: int = 0,
) -> Iterator[Step]:
    """Yield T + 1 :class:`Step` records of guided sampling from start to goal (7 joints each).

    ``late_updates``: guidance steps per denoising step in the last quarter of the schedule, each from the
    gradient where the previous one led (as MPD does); ``refine_steps``: noise-free guidance steps on the
    final sample, at the last step's scales, each guide's batch under the swept volume of the guide's
    clearance: an intersection guide frees the waypoints only, and the path must be free between them too.
    The last record holds the refined sample."""
    if late_updates < 1 or refine_steps < 0:
        raise ValueError(f"late_updates must be >= 1 and refine_steps >= 0, got {late_updates} and {refine_steps}")
    space = model.config.space
    device = next(model.parameters()).device
    if not guides:
        raise ValueError("guided_steps needs at least one guide (with guidance=False it only reports costs)")
    g = len(guides)
    start = torch.as_tensor(start, dtype=torch.float32, device=device)
    goal = torch.as_tensor(goal, dtype=torch.float32, device=device)
    start_n = normalisation.normalise(start[..., None])[..., 0]
    goal_n = normalisation.normalise(goal[..., None])[..., 0]
    scale = (normalisation.high - normalisation.low).to(device)[:, None] / 2  # d radians / d normalised, (7, 1)
    x = torch.randn((g, n, model.config.channels, model.config.length), generator=generator, device=device)
    x = fix_endpoints(x, start_n, goal_n)
    interior = torch.ones_like(x[0, 0])
    interior[:, 0] = interior[:, -1] = 0  # the ends are fixed: no guidance there

    # (T, G, 1, 1, 1): every step's guide scales, made once rather than one small tensor per step.
    # Guides' start steps are trained timesteps, also under a respaced schedule.
    weights = torch.tensor(
        [[gd.weight(int(t)) for gd in guides] for t in schedule.model_steps.tolist()], device=device
    )[..., None, None, None]

    def evaluate(x_n: torch.Tensor, with_grad: bool, guides: tuple[Guide, ...] = guides):
        """x_t in radians, its waypoints, the gradient (with_grad) and a function giving the costs."""
        x_rad = fix_endpoints(normalisation.denormalise(x_n), start, goal)
        q = decode(x_rad, space)
        if not with_grad:
            return x_rad, q, None, lambda: guide_costs_and_gradient(checker, guides, q, with_grad=False)[:2]
        terms, colliding, grad_q = guide_costs_and_gradient(checker, guides, q)  # one forward kinematics pass
        return x_rad, q, decode_gradient(grad_q, space, x_rad.shape[-1]) * interior, lambda: (terms, colliding)

    def step_from(grad: torch.Tensor, t: int) -> torch.Tensor:
        """The guidance step in normalised units: each guide's step has size lambda whatever its cost's scale."""
        grad_n = grad * scale  # chain rule: x_rad = scale * x_n + offset
        norm = grad_n.flatten(-2).norm(dim=-1)[..., None, None].clamp_min(1e-9)
        return -weights[t] * grad_n / norm

    zeros = torch.zeros_like(x)
    late = schedule.steps // 4
    for t in reversed(range(schedule.steps)):
        x_rad, q, grad, costs = evaluate(x, guidance)
        update = None
        if guidance:
            update = step_from(grad, t)
            for _ in range(late_updates - 1 if t < late else 0):
                update = update + step_from(evaluate(x + update, True)[2], t)
        yield Step(
            t + 1, x_rad, q, zeros if grad is None else grad, zeros if update is None else update * scale, costs, space
        )
        x = fix_endpoints(denoise_step(model, schedule, x, t, generator, guidance=update), start_n, goal_n)
        if not torch.isfinite(x).all():
            bad = (~torch.isfinite(x)).flatten(1).any(-1).nonzero()[:, 0].tolist()
            raise SamplerError(f"non-finite values at diffusion step {t} in guide(s) {bad}")
    swept = tuple(dataclasses.replace(gd, kind=GuideKind.SWEPT) for gd in guides)
    for _ in range(refine_steps if guidance else 0):
        x = fix_endpoints(x + step_from(evaluate(x, True, swept)[2], 0), start_n, goal_n)
    x_rad, q, _, costs = evaluate(x, False)
    yield Step(0, x_rad, q, zeros, zeros, costs, space)
