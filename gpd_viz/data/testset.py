"""Held-out test problems: scene files per family, from seeds the training data never uses.

Each problem gets ``meta.solvable``: whether RRT-Connect found a valid path within
``time_limit`` seconds (a known-solvable problem; ``false`` means not known).
Training scenes use ``(seed, index)`` seed sequences; these use ``TEST_SEED_BASE + k``.
"""

from __future__ import annotations

import json
from pathlib import Path

from tqdm import tqdm

from ..collision import ExactChecker
from ..ompl_planner import plan
from ..scene import Scene, save_scene
from .scenegen import FAMILIES, make_problem

TEST_SEED_BASE = 10_000_000


def make_test_set(out: str | Path, per_family: int = 100, families=FAMILIES, time_limit: float = 5.0,
                  progress: bool = True) -> dict[str, int]:
    """Write ``out/<family>/<family>_NNNN.json``; skips files already there. Returns solvable counts."""
    import torch

    torch.set_num_threads(1)
    out = Path(out)
    solvable: dict[str, int] = {}
    jobs = [(f, k) for f in families for k in range(per_family)]
    for family, k in tqdm(jobs, desc="test set", unit="problem", disable=not progress):
        path = out / family / f"{family}_{k:04d}.json"
        path.parent.mkdir(parents=True, exist_ok=True)
        if not path.exists():
            seed = TEST_SEED_BASE + FAMILIES.index(family) * 100_000 + k
            scene = make_problem(family, seed, name=f"{family}_{k:04d}")
            with ExactChecker(scene) as checker:
                result = plan(checker, scene.start, scene.goal.joints, time_limit=time_limit, seed=seed)
                ok = result.solved and checker.check_path(result.path).valid
            meta = {"family": family, "seed": seed, "solvable": bool(ok), "solvable_by": f"rrt-connect {time_limit:g} s"}
            save_scene(Scene(scene.name, scene.obstacles, scene.start, scene.goal, scene.robot, meta=meta), path)
        solvable[family] = solvable.get(family, 0) + int(json.loads(path.read_text())["meta"]["solvable"])
    return solvable
