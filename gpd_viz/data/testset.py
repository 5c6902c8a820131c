"""Held-out test problems: scene files per family, from seeds the training data never uses.

Each problem gets ``meta.solvable``: whether ``planner`` (RRT-Connect by default) found a
valid path within ``time_limit`` seconds, and ``meta.solvable_by`` names that planner and
time (a known-solvable problem; ``false`` means not known). With ``solvable_only`` (the
hard sets: every problem proven solvable), a problem not proven is replaced by the next
attempt's seed, up to :data:`MAX_ATTEMPTS`; ``meta.attempt`` says which one was kept.
Training scenes use ``(seed, index)`` seed sequences; these use plain integers from
``TEST_SEED_BASE`` (see :func:`problem_seed`), and validation sets, for tuning and choosing models
without touching any benchmark set, from ``VALIDATION_SEED_BASE``.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from tqdm import tqdm

from ..clock import Clock
from ..collision import ExactChecker
from ..ompl_planner import PLANNERS, plan
from ..scene import RobotSetup, Scene, save_scene
from .scenegen import ALL_FAMILIES, FAMILIES, make_problem

TEST_SEED_BASE = 10_000_000
VALIDATION_SEED_BASE = 50_000_000  # above every test seed (20 attempts of 11 families end below 31,100,000)
MAX_ATTEMPTS = 20


def problem_seed(family: str, k: int, attempt: int = 0, base: int = TEST_SEED_BASE) -> int:
    """The seed of problem ``k`` of ``family``; attempts after the first are 1,000,000 apart."""
    return base + ALL_FAMILIES.index(family) * 100_000 + k + attempt * 1_000_000


def _attempt(
    family: str,
    k: int,
    attempt: int,
    time_limit: float,
    planner: str,
    solvable_only: bool,
    clock: Clock,
    base: int,
    robot: RobotSetup | None,
) -> Scene | None:
    """One problem with its solvable flag; None when this seed gives no valid start and goal."""
    seed = problem_seed(family, k, attempt, base)
    try:
        scene = make_problem(family, seed, name=f"{family}_{k:04d}", robot=robot)
    except RuntimeError:
        if not solvable_only:
            raise
        return None
    with ExactChecker(scene) as checker:
        result = plan(checker, scene.start, scene.goal.joints, time_limit, planner=planner, seed=seed, clock=clock)
        ok = result.solved and checker.check_path(result.path).valid
    meta = {
        "family": family,
        "seed": seed,
        "solvable": bool(ok),
        "solvable_by": f"{planner} {time_limit:g} s" + ("" if clock is Clock.WALL else " CPU"),
        "proof_time_s": round(result.time_s, 3),
    }
    if attempt:
        meta["attempt"] = attempt
    if base != TEST_SEED_BASE:
        meta["seed_base"] = base
    return Scene(scene.name, scene.obstacles, scene.start, scene.goal, scene.robot, meta=meta)


def make_test_set(
    out: str | Path,
    per_family: int = 100,
    families=FAMILIES,
    time_limit: float = 5.0,
    progress: bool = True,
    planner: str = "rrt-connect",
    solvable_only: bool = False,
    clock: Clock | str = Clock.WALL,
    seed_base: int = TEST_SEED_BASE,
    robot: str | Path | None = None,
) -> dict[str, int]:
    """Write ``out/<family>/<family>_NNNN.json``; skips files already there (so a rerun resumes).
    ``time_limit`` counts seconds of ``clock`` (:mod:`gpd_viz.clock`); ``seed_base`` is
    ``VALIDATION_SEED_BASE`` for a validation set; ``robot`` a prepared robot's folder (default: the Panda),
    which the scene files name relative to themselves.

    Returns the known-solvable count per family.
    """
    import torch

    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose from {', '.join(PLANNERS)}")
    torch.set_num_threads(1)
    clock = Clock.parse(clock, "clock")
    out = Path(out)
    setup = None
    if robot is not None:
        from ..robot_card import load_card

        setup = load_card(robot).setup()
    solvable: dict[str, int] = {}
    rejected = 0
    jobs = [(f, k) for k in range(per_family) for f in families]  # round-robin: a stopped run has some of each
    bar = tqdm(jobs, desc="test set", unit="problem", disable=not progress)
    for family, k in bar:
        path = out / family / f"{family}_{k:04d}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists():
            for attempt in range(MAX_ATTEMPTS if solvable_only else 1):
                scene = _attempt(family, k, attempt, time_limit, planner, solvable_only, clock, seed_base, setup)
                if scene is not None and (scene.meta["solvable"] or not solvable_only):
                    break
                rejected += 1
                bar.set_postfix(rejected=rejected)
            else:
                bar.write(f"warning: {path}: no problem proven solvable in {MAX_ATTEMPTS} attempts; left out")
                continue
            if setup is not None:  # the card as the file's own folder reaches it
                card = os.path.relpath(Path(robot).resolve(), path.parent.resolve())
                scene = dataclasses.replace(scene, robot=dataclasses.replace(scene.robot, card=card))
            tmp = path.with_suffix(".tmp")  # a file is there whole or not at all, for resuming
            save_scene(scene, tmp)
            tmp.replace(path)
        solvable[family] = solvable.get(family, 0) + int(json.loads(path.read_text())["meta"]["solvable"])
    return solvable
