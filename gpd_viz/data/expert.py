"""Expert trajectories for the prior: plan, fit 8 control points, repair, judge.

1. OMPL plans a joint-space path (:mod:`gpd_viz.ompl_planner`).
2. :func:`gpd_viz.smoothing.fit_path` resamples it by arc length, fits ``c + 1``
   control points per joint with the ends pinned (squeezing a piecewise-linear path
   into a degree-7 polynomial is also what smooths it) and repairs a fit that collides.
3. Accepted only if the *fitted polynomial* passes the exact checker and its
   jerk is under a bound. Every rejection has a reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .. import bernstein
from ..clock import Clock
from ..collision import ExactChecker, SphereChecker
from ..ompl_planner import plan
from ..smoothing import fit_path

REJECTIONS = ("plan_failed", "fit_collides", "jerk")
MAX_JERK = 3000.0  # rad / s^3 over a unit-duration trajectory: rejects wild fits
PLAN_RESOLUTION = 0.05  # rad between the planner's motion checks


@dataclass(frozen=True)
class Expert:
    alpha: np.ndarray | None  # (7, c + 1) control points, None if rejected
    waypoints: np.ndarray | None  # (H, 7) the decoded polynomial
    rejection: str | None  # one of REJECTIONS, None if accepted
    repaired: bool = False  # the fit collided and the repair fixed it
    fit_error: float = float("nan")  # max |fit - resampled path| in rad, before any repair


def max_jerk(alpha: np.ndarray) -> float:
    jerk = alpha @ bernstein.jerk_basis(alpha.shape[-1] - 1, dtype=torch.float64).numpy()
    return float(np.abs(jerk).max())


def expert_trajectory(
    checker: ExactChecker,
    spheres: SphereChecker,
    start,
    goal,
    time_limit: float = 2.0,
    seed: int | None = None,
    degree: int = bernstein.DEGREE,
    clock: Clock = Clock.WALL,
) -> Expert:
    """Plan from start to goal (``time_limit`` seconds of ``clock``) and turn the path into an accepted
    polynomial, or say why not."""
    # The raw path only guides the fit, and the fit is judged densely: plan at a coarse step.
    result = plan(
        checker,
        start,
        goal,
        time_limit=time_limit,
        seed=seed,
        resolution=PLAN_RESOLUTION,
        simplify_limit=0.2,
        clock=clock,
    )
    if not result.solved:
        return Expert(None, None, "plan_failed")
    fit = fit_path(checker, spheres, result.path, degree)
    if not fit.valid:
        return Expert(None, None, "fit_collides", fit_error=fit.fit_error)
    if max_jerk(fit.alpha) > MAX_JERK:
        return Expert(None, None, "jerk", fit_error=fit.fit_error)
    return Expert(fit.alpha, fit.waypoints, None, fit.repaired, fit.fit_error)
