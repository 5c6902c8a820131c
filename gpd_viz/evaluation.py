"""Judging a planned path the same way for every planner, and its quality figures.

A path succeeds when it starts at the start, reaches the goal (joint goals: every
joint within 0.01 rad; pose goals: the link within 1 cm and 15 degrees of the
pose) and the exact checker finds it within limits and collision-free when
densified to 0.01 rad steps.

Quality figures, defined alike for smooth and piecewise-linear paths:

- path length: sum of the joint-space lengths of the segments, rad;
- jerk: the path resampled to 50 waypoints evenly spaced by arc length over a unit
  duration, ``max |d^3 q / dt^3|`` by finite differences, rad/s^3 (corners of
  piecewise-linear paths show up as large jerk, as they would on a robot).
"""

from __future__ import annotations

import math

import numpy as np
import torch

from .geometry import quaternion_xyzw_to_matrix
from .planners import Context
from .scene import JointGoal, PoseGoal
from .smoothing import jerk  # noqa: F401 - defined beside the smoothing that minds it

GOAL_JOINT_TOL = 0.01  # rad
GOAL_POSITION_TOL = 0.01  # m
GOAL_ANGLE_TOL = math.radians(15.0)


def judge(context: Context, path: np.ndarray | None) -> str | None:
    """Why the path fails the problem, or None if it solves it."""
    if path is None:
        return "no path"
    path = np.asarray(path, dtype=np.float64)
    d = context.robot.dof
    if path.ndim != 2 or path.shape[1] != d or len(path) < 2:
        return f"path has shape {path.shape}, expected (K >= 2, {d})"
    if not np.isfinite(path).all():
        return "path has non-finite values"
    if np.abs(path[0] - context.start).max() > 1e-6:
        return f"path does not begin at the start (off by {np.abs(path[0] - context.start).max():.3g} rad)"
    miss = goal_miss(context, path[-1])
    if miss:
        return miss
    verdict = context.exact.check_path(path)
    return None if verdict.valid else f"waypoint {verdict.waypoint}: {verdict.reason}"


def goal_miss(context: Context, q: np.ndarray) -> str | None:
    """Why configuration q does not reach the scene's goal, or None."""
    goal = context.scene.goal
    if isinstance(goal, JointGoal):
        err = float(np.abs(q - np.asarray(goal.joints)).max())
        return None if err <= GOAL_JOINT_TOL else f"misses the goal by {err:.4f} rad"
    assert isinstance(goal, PoseGoal)
    robot = context.robot
    pose = robot.link_pose(torch.as_tensor(q, dtype=robot.dtype, device=robot.device), goal.link)
    pose = pose.double().cpu().numpy()
    dist = float(np.linalg.norm(pose[:3, 3] - np.asarray(goal.position)))
    angle = _angle(pose[:3, :3], np.asarray(goal.quaternion_xyzw, dtype=np.float64))
    if dist > GOAL_POSITION_TOL or angle > GOAL_ANGLE_TOL:
        return f"misses the goal pose by {dist * 100:.1f} cm, {math.degrees(angle):.1f} deg"
    return None


def _angle(rotation: np.ndarray, quaternion_xyzw: np.ndarray) -> float:
    """Angle of the rotation between a matrix and a quaternion (x, y, z, w)."""
    target = quaternion_xyzw_to_matrix(torch.as_tensor(quaternion_xyzw, dtype=torch.float64)).numpy()
    cos = (np.trace(target.T @ rotation) - 1) / 2
    return float(math.acos(min(1.0, max(-1.0, cos))))


def path_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
