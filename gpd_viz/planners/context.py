"""The problem all planners of one run share: robot, checkers, start and resolved goal."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..collision import ExactChecker, SphereChecker
from ..robot import Robot, scene_robot
from ..scene import Scene
from ..validity import check_problem


class ProblemError(ValueError):
    """The problem itself is invalid (start or goal), so no planner can solve it."""


@dataclass(kw_only=True)
class Context:
    """Everything the planners of one problem share. Close it (or use ``with``) to free pybullet."""

    scene: Scene
    robot: Robot
    exact: ExactChecker
    spheres: SphereChecker  # with the start and goal as its pinned ends
    start: np.ndarray  # (D,)
    goal: np.ndarray  # (D,): the joint goal, or the IK solution of a pose goal

    @classmethod
    def build(cls, scene: Scene, device: torch.device | str = "cpu", seed: int = 0) -> Context:
        """Checkers for ``scene`` and its resolved goal; :class:`ProblemError` if start or goal is invalid."""
        robot = scene_robot(scene, device=device)
        exact = ExactChecker(scene, robot)
        report = check_problem(scene, exact, seed)
        if not report.valid:
            exact.close()
            raise ProblemError("; ".join(report.messages()))
        start, goal = np.asarray(scene.start, dtype=np.float64), np.asarray(report.goal, dtype=np.float64)
        spheres = SphereChecker(scene, robot, ends=(start, goal))
        return cls(scene=scene, robot=robot, exact=exact, spheres=spheres, start=start, goal=goal)

    def close(self) -> None:
        self.exact.close()

    def __enter__(self) -> Context:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
