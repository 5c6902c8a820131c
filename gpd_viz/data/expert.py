"""Expert trajectories for the prior: plan, resample, fit 8 control points, repair, judge.

1. OMPL plans a joint-space path (:mod:`gpd_viz.ompl_planner`).
2. The path is resampled to ``H`` waypoints evenly by joint-space arc length.
3. Least squares fits ``c + 1`` control points per joint, ends pinned
   (:func:`gpd_viz.bernstein.fit`): squeezing a piecewise-linear path into a
   degree-7 polynomial is also what smooths it.
4. A fitted polynomial that collides is repaired: a few dozen gradient steps on
   the interior control points against the sphere penetration cost (with a
   clearance), pulled toward the fit, then judged again.
5. Accepted only if the *fitted polynomial* passes the exact checker and its
   jerk is under a bound. Every rejection has a reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .. import bernstein
from ..collision import ExactChecker, SphereChecker
from ..ompl_planner import plan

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


def resample(path: np.ndarray, horizon: int = bernstein.HORIZON) -> np.ndarray:
    """(K, 7) piecewise-linear path -> (horizon, 7) waypoints evenly spaced by arc length."""
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(lengths)])
    if s[-1] == 0:
        return np.repeat(path[:1], horizon, axis=0)
    targets = np.linspace(0.0, s[-1], horizon)
    return np.stack([np.interp(targets, s, path[:, j]) for j in range(path.shape[1])], axis=1)


def repair(alpha: torch.Tensor, spheres: SphereChecker, clearance: float = 0.02, steps: int = 40,
           lr: float = 0.02, pull: float = 0.1) -> torch.Tensor:
    """Push a fitted polynomial's control points (7, c + 1) out of collision, ends fixed.

    Minimises sum over waypoints and spheres of relu(clearance - d)^2 plus
    ``pull`` * |alpha - alpha_fit|^2, by normalised gradient steps on the interior points.
    """
    basis = bernstein.basis(alpha.shape[-1] - 1, bernstein.HORIZON, alpha.dtype, alpha.device)
    fitted = alpha.detach()
    interior = fitted[:, 1:-1].clone().requires_grad_(True)
    for _ in range(steps):
        a = torch.cat([fitted[:, :1], interior, fitted[:, -1:]], dim=1)
        q = (a @ basis).T  # (H, 7)
        d = spheres.obstacle_distance(q)
        cost = (clearance - d).clamp_min(0).square().sum() + pull * (a - fitted).square().sum()
        (grad,) = torch.autograd.grad(cost, interior)
        if not torch.isfinite(grad).all() or grad.norm() == 0:
            break
        with torch.no_grad():
            interior -= lr * grad / grad.norm().clamp_min(1e-9) * interior.shape[1] ** 0.5
    return torch.cat([fitted[:, :1], interior.detach(), fitted[:, -1:]], dim=1)


def max_jerk(alpha: np.ndarray) -> float:
    jerk = alpha @ bernstein.jerk_basis(alpha.shape[-1] - 1, dtype=torch.float64).numpy()
    return float(np.abs(jerk).max())


def expert_trajectory(checker: ExactChecker, spheres: SphereChecker, start, goal, time_limit: float = 2.0,
                      seed: int | None = None, degree: int = bernstein.DEGREE) -> Expert:
    """Plan from start to goal and turn the path into an accepted polynomial, or say why not."""
    # The raw path only guides the fit, and the fit is judged densely: plan at a coarse step.
    result = plan(checker, start, goal, time_limit=time_limit, seed=seed, resolution=PLAN_RESOLUTION,
                  simplify_limit=0.2)
    if not result.solved:
        return Expert(None, None, "plan_failed")
    path = resample(result.path)
    alpha = bernstein.fit(torch.as_tensor(path.T, dtype=torch.float64), degree)
    fit_error = float(np.abs(bernstein.decode(alpha).T.numpy() - path).max())
    repaired = False
    if not checker.check_path(bernstein.decode(alpha).T.numpy()).valid:
        alpha = repair(alpha.to(spheres.robot.dtype), spheres).double()
        repaired = True
        if not checker.check_path(bernstein.decode(alpha).T.numpy()).valid:
            return Expert(None, None, "fit_collides", fit_error=fit_error)
    alpha_np = alpha.numpy()
    if max_jerk(alpha_np) > MAX_JERK:
        return Expert(None, None, "jerk", fit_error=fit_error)
    return Expert(alpha_np, bernstein.decode(alpha).T.numpy(), None, repaired, fit_error)
