"""Joint paths squeezed into Bernstein polynomials that stay collision-free.

Used twice: the expert data turns each planner path into 8 control points per joint,
and stitching smooths its result, whose piecewise-linear RRT-Connect stitches leave
corners (a corner is a jerk spike).

1. The path is resampled to ``H`` waypoints evenly by joint-space arc length.
2. Least squares fits ``c + 1`` control points per joint, ends pinned
   (:func:`gpd_viz.bernstein.fit`): squeezing the path into a low-degree polynomial
   is what smooths it.
3. A fitted polynomial that collides is repaired: a few dozen gradient steps on the
   interior control points against the sphere penetration cost (with a clearance),
   pulled toward the fit, then judged again by the exact checker.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from . import bernstein
from .collision import ExactChecker, SphereChecker

SMOOTHING_DEGREES = (7, 11, 15)  # tried in turn: the lowest degree whose polynomial is free wins
JERK_WAYPOINTS = 50


@dataclass(frozen=True)
class Fit:
    alpha: np.ndarray  # (7, c + 1) control points
    waypoints: np.ndarray  # (H, 7) the decoded polynomial
    valid: bool  # the polynomial passes the exact checker
    repaired: bool  # the plain fit collided and the repair was tried
    fit_error: float  # max |fit - resampled path| in rad, before any repair


def resample(path: np.ndarray, horizon: int = bernstein.HORIZON) -> np.ndarray:
    """(K, 7) piecewise-linear path -> (horizon, 7) waypoints evenly spaced by arc length."""
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(lengths)])
    if s[-1] == 0:
        return np.repeat(path[:1], horizon, axis=0)
    targets = np.linspace(0.0, s[-1], horizon)
    return np.stack([np.interp(targets, s, path[:, j]) for j in range(path.shape[1])], axis=1)


def waypoint_jerk(q: np.ndarray) -> np.ndarray:
    """Max |d^3 q / dt^3| (rad/s^3) by third differences of waypoints (..., H, 7) over a unit duration -> (...)."""
    dt = 1.0 / (q.shape[-2] - 1)
    return np.abs(np.diff(q, 3, axis=-2)).max(axis=(-2, -1)) / dt**3


def jerk(path: np.ndarray) -> float:
    """:func:`waypoint_jerk` of ``path`` (K, 7) resampled by arc length to 50 waypoints: defined alike for
    smooth and piecewise-linear paths."""
    return float(waypoint_jerk(resample(np.asarray(path, dtype=np.float64), JERK_WAYPOINTS)))


def repair(
    alpha: torch.Tensor,
    spheres: SphereChecker,
    clearance: float = 0.02,
    steps: int = 40,
    lr: float = 0.02,
    pull: float = 0.1,
) -> torch.Tensor:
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


def fit_path(checker: ExactChecker, spheres: SphereChecker, path: np.ndarray, degree: int = bernstein.DEGREE) -> Fit:
    """Fit ``path`` (K, 7) with a degree-``degree`` polynomial, repair it if it collides, judge it."""
    waypoints = resample(np.asarray(path, dtype=np.float64))
    alpha = bernstein.fit(torch.as_tensor(waypoints.T), degree)
    decoded = bernstein.decode(alpha).T.numpy()
    fit_error = float(np.abs(decoded - waypoints).max())
    if checker.check_path(decoded).valid:
        return Fit(alpha.numpy(), decoded, True, False, fit_error)
    alpha = repair(alpha.to(device=spheres.robot.device, dtype=spheres.robot.dtype), spheres).double().cpu()
    decoded = bernstein.decode(alpha).T.numpy()
    return Fit(alpha.numpy(), decoded, checker.check_path(decoded).valid, True, fit_error)


def smooth(
    checker: ExactChecker, spheres: SphereChecker, path: np.ndarray, degrees: tuple[int, ...] = SMOOTHING_DEGREES
) -> Fit | None:
    """The lowest-degree free polynomial near ``path`` (same start and goal), or None if none is free."""
    for degree in degrees:
        fit = fit_path(checker, spheres, path, degree)
        if fit.valid:
            return fit
    return None
