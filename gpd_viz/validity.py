"""Is a problem well posed, and which paths pass? Judged by the exact checker; pose goals solved by IK.

A start or goal is valid when it is within the joint limits and collision-free under
:class:`~gpd_viz.collision.ExactChecker`. A pose goal is turned into joints by IK:
solutions offered by the problem are tried first, then the robot's own batched IK;
collision-free solutions are preferred and the one nearest the start is chosen.
:func:`resolve_goal` is the one place a goal is solved: the planners' context and the
app's goal ghost both take its answer.

:func:`paths_pass` gives the exact verdict on a batch of paths (a diffusion step's samples).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .collision import ExactChecker, densify
from .ik import IKError, IKOptions, solve
from .scene import JointGoal, PoseGoal, Scene


@dataclass(frozen=True)
class ProblemReport:
    start_problem: str | None  # why the start is invalid, None if it is valid
    goal_problem: str | None  # why the goal is invalid or unreachable, None if valid
    goal: tuple[float, ...] | None  # the goal in joints (for pose goals: the chosen IK solution)

    @property
    def valid(self) -> bool:
        return self.start_problem is None and self.goal_problem is None

    def messages(self) -> list[str]:
        return [
            f"{field}: {problem}"
            for field, problem in (("start", self.start_problem), ("goal", self.goal_problem))
            if problem
        ]


def resolve_goal(scene: Scene, checker: ExactChecker, seed: int = 0, num_seeds: int = 64) -> tuple[float, ...]:
    """The goal as 7 joints. For a pose goal: IK, collision-free, nearest the start.

    Raises :class:`~gpd_viz.ik.IKError` with the reason when no valid solution exists.
    """
    if isinstance(scene.goal, JointGoal):
        return scene.goal.joints
    goal: PoseGoal = scene.goal
    robot = checker.robot
    start = torch.tensor(scene.start, dtype=robot.dtype, device=robot.device)
    seeds = torch.tensor([*goal.candidates, scene.start], dtype=robot.dtype, device=robot.device)

    def valid(q: torch.Tensor) -> torch.Tensor:
        return torch.tensor([checker.config_problem(row) is None for row in q.double().cpu().numpy()], device=q.device)

    q = solve(
        robot,
        goal.position,
        goal.quaternion_xyzw,
        seeds=seeds,
        near=start,
        valid=valid,
        generator=torch.Generator(device=robot.device).manual_seed(seed),
        options=IKOptions(goal.link, num_seeds=max(num_seeds, len(seeds) + 16)),
    )
    return tuple(float(v) for v in q.double().cpu().numpy())


def check_problem(scene: Scene, checker: ExactChecker | None = None, seed: int = 0) -> ProblemReport:
    """Judge a problem's start and goal with the exact checker (built here if not given)."""
    own = checker is None
    checker = checker or ExactChecker(scene)
    try:
        start_problem = checker.config_problem(np.asarray(scene.start))
        try:
            goal = resolve_goal(scene, checker, seed)
        except IKError as e:
            return ProblemReport(start_problem, str(e), None)
        goal_problem = checker.config_problem(np.asarray(goal)) if isinstance(scene.goal, JointGoal) else None
        return ProblemReport(start_problem, goal_problem, goal)
    finally:
        if own:
            checker.close()


def paths_pass(checker: ExactChecker, paths: np.ndarray) -> np.ndarray:
    """(M, H, 7) paths -> (M,) bool: within limits and collision-free under the exact checker, densified
    as :meth:`ExactChecker.check_path` does.

    The same verdicts as ``check_path`` per path, for less: every path's waypoints are checked before any
    path's dense samples (a colliding sample most often collides at a waypoint, so its dense check is
    skipped), and a configuration several paths share (the pinned start and goal) is checked once.
    """
    paths = np.asarray(paths, dtype=np.float64)
    d = checker.robot.dof
    if paths.ndim != 3 or paths.shape[-1] != d:
        raise ValueError(f"paths must have shape (M, H, {d}), got {paths.shape}")
    verdicts: dict[bytes, bool] = {}

    def free(q: np.ndarray) -> bool:  # of collisions: the limits are checked for all configurations at once
        key = q.tobytes()
        if key not in verdicts:
            verdicts[key] = checker.collision(q) is None
        return verdicts[key]

    # pybullet judges one configuration per call: these loops are its batch.
    inside = checker.within_limits(paths).all(axis=1)
    passed = np.array([inside[m] and all(free(q) for q in path) for m, path in enumerate(paths)], dtype=bool)
    for m in np.flatnonzero(passed):
        samples = densify(paths[m])[0]
        passed[m] = checker.within_limits(samples).all() and all(free(q) for q in samples)
    return passed
