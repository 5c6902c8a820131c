"""Joint-space planning with OMPL (RRT-Connect and friends), validity from the exact checker.

Used as the expert planner for training data, as the ``rrt-connect`` baseline, and
as the local planner that stitches diffusion samples together. By default motions
are checked at ``MAX_STEP`` rad in the joint space's Euclidean metric, so no joint
moves more than that between checked states: the same density as
:meth:`ExactChecker.check_path`.
"""

from __future__ import annotations

import atexit
import os
from dataclasses import dataclass

import numpy as np

from .clock import Clock
from .collision import MAX_STEP, ExactChecker

PLANNERS = ("rrt-connect", "bit-star", "rrt-star")


def _ompl():
    """Import OMPL with its console log off and its exit-time leak report silenced."""
    from ompl import base, geometric, util

    if not getattr(_ompl, "ready", False):
        util.setLogLevel(util.LogLevel.LOG_NONE)
        # nanobind lists "leaked" binding objects after atexit handlers, at module teardown;
        # they are OMPL's static singletons, not our leaks, so stderr is closed by then.
        atexit.register(lambda: os.dup2(os.open(os.devnull, os.O_WRONLY), 2))
        _ompl.ready = True
    return base, geometric, util


@dataclass(frozen=True)
class PlanResult:
    path: np.ndarray | None  # (K, 7) waypoints from start to goal, None if not solved
    solved: bool
    time_s: float
    failure: str | None = None


def plan(
    checker: ExactChecker,
    start,
    goal,
    time_limit: float = 2.0,
    planner: str = "rrt-connect",
    simplify: bool = True,
    seed: int | None = None,
    resolution: float = MAX_STEP,
    simplify_limit: float = 0.5,
    clock: Clock = Clock.WALL,
) -> PlanResult:
    """Plan from ``start`` to ``goal`` (7 joints each) within ``time_limit`` seconds of ``clock``.

    Motions are checked every ``resolution`` rad (Euclidean in joint space); a coarser
    resolution plans faster but the path must then be judged again densely, as the
    expert data pipeline does with its fitted polynomials. Simplification gets at most
    ``simplify_limit`` seconds.
    """
    base, geometric, util = _ompl()
    clock = Clock.parse(clock, "clock")
    t0 = clock.now()
    start, goal = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    for name, q in (("start", start), ("goal", goal)):
        problem = checker.config_problem(q)
        if problem:
            return PlanResult(None, False, clock.now() - t0, f"{name} invalid: {problem}")
    if seed is not None:
        util.RNG.setSeed(int(seed) + 1)  # OMPL refuses seed 0

    d = checker.robot.dof
    space = base.RealVectorStateSpace(d)
    bounds = base.RealVectorBounds(d)
    lower, upper = checker.robot.lower.double().cpu().numpy(), checker.robot.upper.double().cpu().numpy()
    for i in range(d):
        bounds.setLow(i, float(lower[i]))
        bounds.setHigh(i, float(upper[i]))
    space.setBounds(bounds)
    setup = geometric.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: checker.collision([s[i] for i in range(d)]) is None)
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())
    states = []
    for q in (start, goal):
        s = space.allocState()
        for i in range(d):
            s[i] = float(q[i])
        states.append(s)
    setup.setStartAndGoalStates(states[0], states[1])
    setup.setPlanner(
        {"rrt-connect": geometric.RRTConnect, "bit-star": geometric.BITstar, "rrt-star": geometric.RRTstar}[planner](
            info
        )
    )
    status = setup.solve(_budget(base, clock, time_limit))
    unit = "s" if clock is Clock.WALL else "CPU s"
    if not setup.haveExactSolutionPath():
        return PlanResult(None, False, clock.now() - t0, f"no path found in {time_limit:g} {unit} ({status})")
    if simplify:
        setup.simplifySolution(_budget(base, clock, simplify_limit))
    solution = setup.getSolutionPath()
    path = np.array([[solution.getState(k)[i] for i in range(d)] for k in range(solution.getStateCount())])
    return PlanResult(path, True, clock.now() - t0)


def _budget(base, clock: Clock, seconds: float):
    """``seconds`` for OMPL: a plain number (its own wall-clock timer) or, on the CPU clock, a termination
    condition that OMPL polls as it plans."""
    if clock is Clock.WALL:
        return seconds
    deadline = clock.now() + seconds
    return base.PlannerTerminationCondition(lambda: clock.now() > deadline)
