"""Sharded, resumable, parallel generation of expert trajectories.

A job is a :class:`GenConfig`; its families may be any of :data:`~.scenegen.ALL_FAMILIES`, and a
hard family's problems are task-to-task between two regions, like its test problems. Scene ``i``
of the job is made from seed ``(config.seed, i)`` alone, so any shard can be (re)made by any
worker, in any order, on one machine or on a Ray cluster, with the same result. Shard ``k``
holds scenes ``[k * shard_size, (k + 1) * shard_size)`` and is written
atomically (temporary file, then rename): a restarted job skips finished
shards and loses nothing but the shards in flight.

Shard ``shard_00012.npz``: ``alpha`` float32 (N, 7, 8) control points,
``waypoints`` float32 (N, 50, 7), ``scene_id`` int64 (N,), ``kind`` (N,)
str (task_task / neutral_task / task_neutral), ``scenes`` (JSON: the shard's
scenes, obstacles and robot set-up, by id), ``stats`` (JSON: counts of every
outcome and the fit errors). ``dataset.json`` holds the job's config. Shards packed into part files
(:mod:`.packing`) count as finished.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..clock import Clock
from ..ray_cluster import init_ray
from ..scene import MAX_FINGER_OPENING, RobotSetup
from ..writable import check_writable
from .packing import packed_shards, part_paths, read_part_arrays, shard_files, shard_index, warn_stray

FORMAT = "gpd_viz.dataset/1"


@dataclass(frozen=True)
class GenConfig:
    families: tuple[str, ...] = ("tabletop", "cubby", "merged_cubby", "dresser")
    scenes: int = 5000
    problems_per_scene: int = 12
    shard_size: int = 20  # scenes per shard
    seed: int = 0
    time_limit: float = 1.0  # s of OMPL per problem, on `clock`
    finger_opening: float = 0.04
    robot: str | None = None  # a prepared robot's folder (gpd_viz.robot_card); None: the Panda
    # "cpu": the time limit counts the worker's CPU seconds, so a loaded machine rejects no more problems
    clock: str = "wall"

    def __post_init__(self) -> None:
        from .scenegen import ALL_FAMILIES

        unknown = [f for f in self.families if f not in ALL_FAMILIES]
        if unknown or not self.families:
            raise ValueError(
                f"--families: unknown family {', '.join(unknown) or '(none given)'}; "
                f"expected some of {', '.join(ALL_FAMILIES)}"
            )
        for name in ("scenes", "problems_per_scene", "shard_size"):
            if getattr(self, name) <= 0:
                raise ValueError(f"--{name.replace('_', '-')}: must be positive, got {getattr(self, name)}")
        if not self.time_limit > 0:
            raise ValueError(f"--time-limit: must be positive, got {self.time_limit}")
        if not 0 <= self.finger_opening <= MAX_FINGER_OPENING:  # the scene format's range: the set's scenes must load
            raise ValueError(
                f"--finger-opening: must be within [0, {MAX_FINGER_OPENING}] m per finger, got {self.finger_opening}"
            )
        object.__setattr__(self, "clock", Clock.parse(self.clock, "--clock").value)

    @property
    def shards(self) -> int:
        return -(-self.scenes // self.shard_size)

    @property
    def robot_setup(self) -> RobotSetup:
        """The scenes' robot: the Panda, or the prepared robot's card (read on each call: workers do too)."""
        if self.robot is None:
            return RobotSetup(None, self.finger_opening)
        from ..robot_card import load_card

        return load_card(self.robot).setup(self.finger_opening)


def shard_path(out: Path, index: int) -> Path:
    return out / f"shard_{index:05d}.npz"


SCENE_TRIES = 10  # draws per scene index: a crowded draw may leave no free, reachable targets (hard tabletops)


def _usable_scene(config: GenConfig, family: str, name: str, rng: np.random.Generator, robot):
    """The first of up to :data:`SCENE_TRIES` draws of ``family`` that gives two tasks (from two regions, for a
    hard family): (scene, its open exact checker, tasks, their regions, neutral configurations), or None."""
    from ..collision import ExactChecker
    from ..scene import JointGoal, Scene
    from .scenegen import HARD_FAMILIES, family_scene, neutral, solve_targets
    from .workspace import setup_workspace

    zero = (0.0,) * robot.dof
    for _ in range(SCENE_TRIES):
        obstacles, targets = family_scene(family, rng, setup_workspace(robot.setup))
        scene = Scene(name, tuple(obstacles), zero, JointGoal(zero), config.robot_setup)
        checker = ExactChecker(scene, robot)
        solved = solve_targets(targets, checker, rng, count=config.problems_per_scene + 1)
        tasks, regions = [q for q, _ in solved], [t.region for _, t in solved]
        homes = [
            q
            for q in (neutral(rng, robot.ready) for _ in range(config.problems_per_scene))
            if checker.config_problem(q) is None
        ]
        if len(tasks) >= 2 and (family not in HARD_FAMILIES or len(set(regions)) >= 2):
            return scene, checker, tasks, regions, homes
        checker.close()
    return None


def _scene_problems(config: GenConfig, scene_index: int, stats: Counter, fit_errors: list):
    """Yield (scene, kind, Expert) for the problems of one scene."""
    from ..collision import SphereChecker
    from ..robot import Robot
    from .expert import expert_trajectory
    from .scenegen import HARD_FAMILIES, KINDS, endpoints

    rng = np.random.default_rng([config.seed, scene_index])
    family = config.families[scene_index % len(config.families)]
    robot = Robot.of(config.robot_setup)
    found = _usable_scene(config, family, f"{family}_{scene_index}", rng, robot)
    if found is None:
        stats["scene_without_tasks"] += 1
        return
    scene, checker, tasks, regions, homes = found
    with checker:
        spheres = SphereChecker(scene, robot)
        hard = family in HARD_FAMILIES  # as their test problems: task to task, between two regions
        pairs = [(a, b) for a in range(len(tasks)) for b in range(len(tasks)) if regions[a] != regions[b]]
        for k in range(config.problems_per_scene):
            kind = "task_task" if hard or not homes else KINDS[k % len(KINDS)]
            i, j = pairs[rng.integers(len(pairs))] if hard else rng.choice(len(tasks), size=2, replace=False)
            home = homes[k % len(homes)] if homes else None
            start, goal = endpoints(kind, tasks[i], tasks[j], home)
            expert = expert_trajectory(
                checker,
                spheres,
                start,
                goal,
                time_limit=config.time_limit,
                seed=int(rng.integers(2**31 - 1)),
                clock=Clock(config.clock),
            )
            if not np.isnan(expert.fit_error):
                fit_errors.append(expert.fit_error)
            stats[expert.rejection or "accepted"] += 1
            stats["repaired"] += int(expert.repaired and expert.rejection is None)
            yield scene, kind, expert


def make_shard(config: GenConfig, index: int, out: Path) -> dict:
    """Generate shard ``index`` and write it atomically. Returns its stats."""
    import torch

    from ..robot import robot_record
    from ..scene import scene_to_dict

    torch.set_num_threads(1)  # one process per core: threads would only fight
    stats: Counter = Counter()
    fit_errors: list[float] = []
    alphas, waypoints, scene_ids, kinds, scenes = [], [], [], [], {}
    t0 = time.perf_counter()
    first = index * config.shard_size
    for scene_index in range(first, min(first + config.shard_size, config.scenes)):
        stats["scenes"] += 1
        for scene, kind, expert in _scene_problems(config, scene_index, stats, fit_errors):
            if expert.rejection is None:
                alphas.append(expert.alpha)
                waypoints.append(expert.waypoints)
                scene_ids.append(scene_index)
                kinds.append(kind)
                scenes[scene_index] = {k: v for k, v in scene_to_dict(scene).items() if k not in ("start", "goal")}
    stats_out = dict(stats, seconds=time.perf_counter() - t0)
    dof = len(robot_record(config.robot_setup)["joints"])
    path = shard_path(out, index)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(
        tmp,
        alpha=np.array(alphas, dtype=np.float32).reshape(-1, dof, 8),
        waypoints=np.array(waypoints, dtype=np.float32).reshape(-1, 50, dof),
        scene_id=np.array(scene_ids, dtype=np.int64),
        kind=np.array(kinds, dtype=str),
        scenes=np.array(json.dumps(scenes)),
        stats=np.array(json.dumps(stats_out)),
        fit_errors=np.array(fit_errors, dtype=np.float32),
    )
    os.replace(tmp, path)
    return stats_out


def prepare(config: GenConfig, out: Path) -> list[int]:
    """Create or re-open the output folder; return the shards still to make."""
    from ..robot import robot_record

    check_writable(out, "--out", folder=True)
    meta = out / "dataset.json"
    wanted = {"format": FORMAT, "config": dataclasses.asdict(config), "robot": robot_record(config.robot_setup)}
    wanted["config"]["families"] = list(config.families)
    if meta.exists():
        try:
            existing = json.loads(meta.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError, RecursionError) as e:  # RecursionError: too deep
            raise ValueError(f"{meta}: unreadable ({e}); remove it or choose another --out") from None
        if not isinstance(existing, dict) or not isinstance(existing.get("config", {}), dict):
            raise ValueError(
                f"{meta}: not a data set's record (an object whose 'config' is an object); "
                "remove it or choose another --out"
            )
        # an option added since the set was made has its default there
        old = dataclasses.asdict(GenConfig()) | {"families": list(GenConfig().families)} | existing.get("config", {})
        # `scenes` may grow between runs: finished shards stay valid
        diff = sorted(k for k in wanted["config"] if k != "scenes" and old.get(k) != wanted["config"][k])
        if existing.get("format") != FORMAT or diff:
            raise ValueError(
                f"{out} holds a data set made with other options ({', '.join(diff) or 'format'} "
                "differ); resume with the same options or choose another --out"
            )
    meta.write_text(json.dumps(wanted, indent=2) + "\n")
    for stale in out.glob("*.tmp.npz"):  # a shard that was being written when a job died
        stale.unlink()
    warn_stray(out)
    packed = packed_shards(out)
    dof = len(wanted["robot"]["joints"])
    return [k for k in range(config.shards) if k not in packed and not _readable(shard_path(out, k), dof)]


def _readable(path: Path, dof: int) -> bool:
    """A finished shard: present and loadable (a truncated or corrupt one is made again)."""
    if not path.exists():
        return False
    try:
        with np.load(path) as shard:
            json.loads(str(shard["stats"]))
            return shard["alpha"].shape[1:] == (dof, 8)
    except Exception:  # any damage: np.load raises several kinds
        print(f"warning: {path} is damaged; it will be made again")
        return False


def _shard_task(task: tuple[GenConfig, int, Path]) -> dict:
    return make_shard(*task)


def _run_local(config: GenConfig, out: Path, pending: list[int], workers: int):
    if workers == 1:
        for k in pending:
            yield make_shard(config, k, out)
        return
    import multiprocessing

    # Leaving the block, by the end or by an interrupt, terminates the workers: none goes on alone.
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        yield from pool.imap_unordered(_shard_task, [(config, k, out) for k in pending])


def _run_ray(config: GenConfig, out: Path, pending: list[int], address: str):
    ray = init_ray(address)
    remote = ray.remote(num_cpus=1)(make_shard)
    refs = [remote.remote(config, k, out) for k in pending]
    while refs:
        done, refs = ray.wait(refs, num_returns=1)
        yield ray.get(done[0])


def run(
    config: GenConfig, out: str | Path, workers: int = 1, ray_address: str | None = None, progress: bool = True
) -> dict:
    """Make every missing shard; returns the totals over the whole data set."""
    from tqdm import tqdm

    if workers <= 0:
        raise ValueError(f"--workers: must be positive, got {workers}")
    out = Path(out)
    pending = prepare(config, out)
    results = _run_ray(config, out, pending, ray_address) if ray_address else _run_local(config, out, pending, workers)
    bar = tqdm(
        total=config.shards,
        initial=config.shards - len(pending),
        unit="shard",
        disable=not progress,
        desc="datagen",
        dynamic_ncols=True,
    )
    accepted, t0 = 0, time.perf_counter()
    with bar:
        for stats in results:
            accepted += stats.get("accepted", 0)
            bar.set_postfix(accepted=accepted, per_s=f"{accepted / (time.perf_counter() - t0):.2f}")
            bar.update(1)
    return summarise(out)


def summarise(out: str | Path) -> dict:
    """Totals over the finished shards of a data set folder."""
    total: Counter = Counter()
    fit_errors = []
    packed: set[int] = set()
    for path in part_paths(Path(out)):
        part = read_part_arrays(path)
        for stats in json.loads(str(part["stats"])).values():
            total.update(stats)
            total["shards"] += 1
        fit_errors.append(part["fit_errors"])
        packed.update(int(k) for k in part["shards"])
    for path in shard_files(Path(out)):
        if shard_index(path) in packed:
            continue
        with np.load(path) as shard:
            total.update(json.loads(str(shard["stats"])))
            fit_errors.append(shard["fit_errors"])
            total["shards"] += 1
    errors = np.concatenate(fit_errors) if fit_errors else np.zeros(0)
    summary = dict(total)
    if len(errors):
        summary["fit_error_max"] = float(errors.max())
        summary["fit_error_p99"] = float(np.percentile(errors, 99))
    return summary
