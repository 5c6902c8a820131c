"""Sampling the unguided prior (the paper's PD baseline), one reusable DDPM step at a time.

A reverse step, in normalised space (data in [-1, 1]):

    eps    = eps_theta(x_t, t)
    x0_hat = clip(x_t / sqrt(abar_t) - sqrt(1 / abar_t - 1) eps, -1, 1)
    mean   = c0_t x0_hat + ct_t x_t  (+ guidance)
    x_{t-1} = mean + sigma_t z,  z ~ N(0, I),  no noise at t = 0.

Clipping x0_hat to the data range is Diffuser / MPD's ``clip_denoised``: at large t
the 1 / sqrt(abar_t) factor (about 1300 at t = 63) would otherwise amplify any error
in eps. The guided sampler passes guidance = -lambda_t * grad_alpha.

Start and goal are enforced by inpainting: positions 0 and L-1 are overwritten with
the normalised start and goal before every step and once more at the end, so the
model always sees them as in training (where x_t's ends are the clean ones), and
every yielded trajectory starts and ends exactly at start and goal.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterator
from dataclasses import dataclass

import torch

from .dataset import Normalisation
from .denoiser import TemporalUNet
from .schedule import Schedule


@dataclass(frozen=True)
class PriorStep:
    t: int  # the step that produced x: T-1 first, 0 (the sample) last
    x: torch.Tensor  # (n, 7, L) radians


@torch.no_grad()
def denoise_step(
    model: TemporalUNet,
    schedule: Schedule,
    x_t: torch.Tensor,
    t: int,
    generator: torch.Generator | None = None,
    guidance: torch.Tensor | None = None,
    clip_x0: bool = True,
) -> torch.Tensor:
    """One reverse step x_t -> x_{t-1} for normalised x_t (..., C, L); guidance is added to the mean."""
    flat = x_t.reshape(-1, *x_t.shape[-2:])  # (B, C, L): the model takes one batch dim
    steps = schedule.model_steps[t].to(x_t.device).expand(flat.shape[0])  # the trained index (respacing)
    eps = model(flat, steps, fast=True).reshape(x_t.shape)  # the fast path: one step for the batch, no autograd
    x0 = schedule.predict_x0(x_t, t, eps)
    if clip_x0:
        x0 = x0.clamp(-1.0, 1.0)
    mean, _ = schedule.posterior(x0, x_t, t)
    if guidance is not None:
        mean = mean + guidance
    if t == 0:
        return mean
    noise = torch.randn(x_t.shape, generator=generator, device=x_t.device, dtype=x_t.dtype)
    return mean + schedule.posterior_std(x_t, t) * noise


def fix_endpoints(x: torch.Tensor, start: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """x (..., C, L) with x[..., 0] = start and x[..., -1] = goal (each broadcastable to (..., C))."""
    x = x.clone()
    x[..., 0] = start
    x[..., -1] = goal
    return x


def prior_steps(
    model: TemporalUNet,
    schedule: Schedule,
    normalisation: Normalisation,
    n: int,
    start: torch.Tensor,
    goal: torch.Tensor,
    generator: torch.Generator | None = None,
) -> Iterator[PriorStep]:
    """Yield the T steps of unguided sampling of n trajectories from start to goal (radians, (D,) or (n, D))."""
    config = model.config
    if int(schedule.model_steps[-1]) != config.T - 1:  # a respaced schedule also ends at T - 1
        raise ValueError(
            f"the schedule has {schedule.steps} steps but the model was trained with T = {config.T} "
            f"(sample in fewer steps with schedule.respaced)"
        )
    device = next(model.parameters()).device
    start = torch.as_tensor(start, dtype=torch.float32, device=device)
    goal = torch.as_tensor(goal, dtype=torch.float32, device=device)
    for name, q in (("start", start), ("goal", goal)):
        if q.shape not in ((config.channels,), (n, config.channels)):
            raise ValueError(
                f"{name} must have shape ({config.channels},) or ({n}, {config.channels}), got {tuple(q.shape)}"
            )
    # As (C, 1) columns, since the normalisation broadcasts along positions.
    start_n = normalisation.normalise(start[..., None])[..., 0]
    goal_n = normalisation.normalise(goal[..., None])[..., 0]
    x = torch.randn((n, config.channels, config.length), generator=generator, device=device)  # x_T
    x = fix_endpoints(x, start_n, goal_n)
    for t in reversed(range(schedule.steps)):
        # Fixing after each step is fixing before the next one, and at the end.
        x = fix_endpoints(denoise_step(model, schedule, x, t, generator), start_n, goal_n)
        # The round trip through the normalisation is not bitwise exact: copy the radians.
        yield PriorStep(t, fix_endpoints(normalisation.denormalise(x), start, goal))


def sample_prior(
    model: TemporalUNet,
    schedule: Schedule,
    normalisation: Normalisation,
    n: int,
    start: torch.Tensor,
    goal: torch.Tensor,
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """n unguided samples (n, 7, L) in radians: control points for "polynomial", waypoints for "waypoint"."""
    (last,) = deque(prior_steps(model, schedule, normalisation, n, start, goal, generator), maxlen=1)  # keeps one step
    return last.x
