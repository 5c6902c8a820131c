"""Starts and goals that pybullet passes but the sphere model flags as colliding.

    python benchmarks/sphere_false_alarms.py [--count 30] [--sets PATH ...] [--show 3]
    python benchmarks/sphere_false_alarms.py --plans 10 [--samples 32] [--sets PATH ...]

For the first ``--count`` valid problems (start and goal passed by the exact checker) of each set
(default: the held-out families in scenes/heldout and the MotionBenchMaker sets in
../shared/benchmarks/motionbenchmaker, plus the bundled scenes), counts the problems whose start or goal
the spheres flag: a sphere penetrating an obstacle (signed distance < 0, no clearance) or two spheres of
the self-collision pairs overlapping, as the guides count them. Prints per set how many problems are
flagged (by obstacle and by self contacts, at the start and at the goal) and the deepest false contacts
with their link, sphere and obstacle. The guides cannot clear a contact at a pinned end: without the
pinned ends' allowance (:meth:`gpd_viz.collision.SphereChecker.path_allowance`) every sample of such a
problem is flagged colliding. The column ``pinned`` counts the problems still flagged at an end with it.

``--plans K`` judges what a user sees instead: gpd's final samples on the first K valid problems of each
set, planned once with the bare spheres and once with the allowance (the planner's default), each sample
judged by the spheres (as the guides flag it) and by pybullet (``validity.paths_pass``). Prints per set and
checker the samples the spheres call free, those pybullet passes, the false alarms (flagged, pybullet
passes) and the misses (called free, pybullet fails), and how many problems gpd solved.
"""

from __future__ import annotations

import argparse
import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from gpd_viz.collision import ExactChecker, SphereChecker
from gpd_viz.importers import load_problems
from gpd_viz.planners import PLANNERS, Context, Options, ProblemError, diffusion_steps
from gpd_viz.planners.stitch import selection_cost
from gpd_viz.robot import Robot
from gpd_viz.scene import Scene
from gpd_viz.validity import check_problem, paths_pass

ROOT = Path(__file__).resolve().parents[1]

MBM = ROOT.parent / "shared" / "benchmarks" / "motionbenchmaker"
DEFAULT_SETS = (
    *(ROOT / "scenes" / "heldout" / n for n in ("dresser", "cubby", "merged_cubby", "tabletop")),
    *(MBM / n for n in ("bookshelf_small_panda", "box_panda", "table_pick_panda")),
)
BUNDLED = tuple(ROOT / "scenes" / f"{n}.json" for n in ("dresser", "cubby", "tabletop", "cubby_holding"))


@dataclass(frozen=True)
class Contact:
    """A contact the sphere model sees at one end of a problem."""

    end: str  # "start" or "goal"
    kind: str  # "obstacle" or "self"
    depth: float  # m, > 0: how far the sphere reaches into the obstacle or the other sphere
    what: str  # e.g. "panda_hand sphere 3 in 'top'"


def deepest_contacts(checker: SphereChecker, q: torch.Tensor) -> list[dict[str, tuple[float, str]]]:
    """Per configuration of q (K, 7): the sphere model's deepest obstacle and self contact, each as
    (depth, description); a depth > 0 is a collision."""
    robot = checker.robot
    names = robot.link_names
    first, link = robot.obstacle_spheres, robot.sphere_link

    def sphere(s: int) -> str:  # its set, link and index among that link's spheres of the set
        start = 0 if s < first else first
        kind = "obstacle" if s < first else "self"
        return f"{names[int(link[s])]} {kind} sphere {int((link[start:s] == link[s]).sum())}"

    with torch.no_grad():
        obstacle = checker.obstacle_distance(q).double()  # (K, S, O)
        self_gap = checker.self_distance(q).double()  # (K, P)
    out = []
    for k in range(q.shape[0]):
        found = {}
        if obstacle.shape[-1]:
            s, o = divmod(int(obstacle[k].argmin()), obstacle.shape[-1])
            found["obstacle"] = (-float(obstacle[k, s, o]), f"{sphere(s)} in '{checker.obstacle_names[o]}'")
        p = int(self_gap[k].argmin())
        i, j = int(checker.self_pairs[0][p]), int(checker.self_pairs[1][p])
        found["self"] = (-float(self_gap[k, p]), f"{sphere(i)} with {sphere(j)}")
        out.append(found)
    return out


def false_alarms(scene: Scene, robot: Robot, goal) -> tuple[list[Contact], bool]:
    """The contacts the spheres see at the pinned ends (start, resolved goal) of a problem pybullet passes,
    and whether an end is still flagged with the pinned ends' allowance."""
    checker = SphereChecker(scene, robot)
    q = torch.tensor(np.array([scene.start, goal]), dtype=robot.dtype)
    contacts = [
        Contact(end, kind, depth, what)
        for end, found in zip(("start", "goal"), deepest_contacts(checker, q))
        for kind, (depth, what) in found.items()
        if depth > 0
    ]
    pinned = SphereChecker(scene, robot, ends=(scene.start, goal))
    path = q[None]  # the two ends as a 2-waypoint path: each end gets its whole allowance
    flagged = bool(pinned.obstacle_hits(pinned.obstacle_centers(path), allowance=pinned.path_allowance(2)).any())
    return contacts, flagged


class _Robots:
    """One Robot per set-up (finger opening, held objects)."""

    def __init__(self):
        self._cache: dict = {}

    def __call__(self, scene: Scene) -> Robot:
        key = (scene.robot.urdf, scene.robot.finger_opening, scene.robot.attached)
        if key not in self._cache:
            self._cache[key] = Robot(scene.robot.urdf, scene.robot.finger_opening, attached=scene.robot.attached)
        return self._cache[key]


def survey(path: Path, count: int, robots: _Robots) -> tuple[int, list[tuple[str, Contact]], int]:
    """The first ``count`` valid problems of a set: how many were judged, the flagged ends, and how many
    problems are still flagged at an end with the allowance."""
    judged, flagged, pinned = 0, [], 0
    for problem in load_problems(path):
        if judged == count:
            break
        robot = robots(problem.scene)
        with ExactChecker(problem.scene, robot) as exact:
            report = check_problem(problem.scene, exact)
        if not report.valid:
            continue
        judged += 1
        contacts, still = false_alarms(problem.scene, robot, report.goal)
        flagged += [(problem.name, c) for c in contacts]
        pinned += still
    return judged, flagged, pinned


@dataclass
class Verdicts:
    """Final samples of gpd runs, counted by the spheres' and pybullet's verdicts."""

    problems: int = 0
    solved: int = 0  # gpd's choice (the lowest selection cost) passes pybullet
    samples: int = 0
    spheres_free: int = 0
    exact_free: int = 0
    false_alarms: int = 0  # flagged by the spheres, passed by pybullet
    misses: int = 0  # called free by the spheres, failed by pybullet


def judge_plans(path: Path, count: int, samples: int) -> dict[str, Verdicts]:
    """gpd on the first ``count`` valid problems of a set, with the bare and the pinned sphere checker."""
    out = {"bare": Verdicts(), "pinned": Verdicts()}
    options = Options(samples=samples)
    for k, problem in enumerate(load_problems(path)):
        if out["bare"].problems == count:
            break
        try:
            context = Context.build(problem.scene, seed=k)
        except ProblemError:
            continue
        with context:
            bare = SphereChecker(problem.scene, context.robot)
            for name, ctx in (("bare", dataclasses.replace(context, spheres=bare)), ("pinned", context)):
                final = list(diffusion_steps(PLANNERS["gpd"], ctx, dataclasses.replace(options, seed=k)))[-1]
                q = final.q.flatten(0, 1)
                flagged = final.colliding.flatten().numpy()
                passed = paths_pass(context.exact, q.double().numpy())
                best = int(selection_cost(ctx, q).argmin())
                v = out[name]
                v.problems += 1
                v.solved += bool(passed[best])
                v.samples += len(passed)
                v.spheres_free += int((~flagged).sum())
                v.exact_free += int(passed.sum())
                v.false_alarms += int((flagged & passed).sum())
                v.misses += int((~flagged & ~passed).sum())
    return out


def print_plans(paths: list[Path], count: int, samples: int) -> None:
    print(
        f"{'set':22s} {'checker':7s} {'problems':>8s} {'solved':>6s} {'samples':>7s} {'spheres free':>12s} "
        f"{'pybullet free':>13s} {'false alarms':>12s} {'misses':>6s}"
    )
    for path in paths:
        name = path.stem if path.is_file() else path.name
        for checker, v in judge_plans(path, count, samples).items():
            print(
                f"{name:22s} {checker:7s} {v.problems:8d} {v.solved:6d} {v.samples:7d} {v.spheres_free:12d} "
                f"{v.exact_free:13d} {v.false_alarms:12d} {v.misses:6d}",
                flush=True,
            )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--count", type=int, default=30, help="valid problems per set")
    parser.add_argument("--sets", nargs="*", type=Path, default=[*DEFAULT_SETS, *BUNDLED])
    parser.add_argument("--show", type=int, default=3, help="deepest flagged ends printed per set")
    parser.add_argument("--plans", type=int, default=0, help="judge gpd's final samples on this many problems")
    parser.add_argument("--samples", type=int, default=32, help="with --plans: samples per run")
    args = parser.parse_args()
    if args.plans:
        print_plans([p for p in args.sets if p.exists()], args.plans, args.samples)
        return
    robots = _Robots()
    worst: tuple[float, str] = (0.0, "none")
    print(
        f"{'set':22s} {'valid':>5s} {'flagged':>7s} {'obstacle':>8s} {'self':>4s} {'starts':>6s} {'goals':>5s} "
        f"{'deepest (mm)':>12s} {'pinned':>6s}"
    )
    for path in args.sets:
        if not path.exists():
            print(f"{path}: not found, skipped")
            continue
        judged, flagged, pinned = survey(path, args.count, robots)

        def problems(kind: str | None = None, end: str | None = None, flagged=flagged) -> int:
            return len({name for name, c in flagged if kind in (None, c.kind) and end in (None, c.end)})

        deepest = max((c.depth for _, c in flagged), default=0.0)
        name = path.stem if path.is_file() else path.name
        print(
            f"{name:22s} {judged:5d} {problems():7d} {problems('obstacle'):8d} {problems('self'):4d} "
            f"{problems(end='start'):6d} {problems(end='goal'):5d} {deepest * 1000:12.2f} {pinned:6d}"
        )
        for problem, c in sorted(flagged, key=lambda f: -f[1].depth)[: args.show]:
            print(f"    {problem} {c.end}: {c.depth * 1000:.2f} mm, {c.kind}: {c.what}")
            if c.depth > worst[0]:
                worst = (c.depth, f"{problem} {c.end}, {c.kind}: {c.what}")
    print(f"worst: {worst[0] * 1000:.2f} mm, {worst[1]}")


if __name__ == "__main__":
    main()
