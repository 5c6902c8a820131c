"""Starts and goals that pybullet passes but the sphere model flags as colliding.

    python tools/sphere_false_alarms.py [--count 30] [--sets PATH ...] [--show 3]

For the first ``--count`` valid problems (start and goal passed by the exact checker) of each set
(default: the held-out families in scenes/heldout and the MotionBenchMaker sets in
../shared/benchmarks/motionbenchmaker, plus the bundled scenes), counts the problems whose start or goal
the spheres flag: a sphere penetrating an obstacle (signed distance < 0, no clearance) or two spheres of
the self-collision pairs overlapping, as the guides count them. Prints per set how many problems are
flagged (by obstacle and by self contacts, at the start and at the goal) and the deepest false contacts
with their link, sphere and obstacle. The guides cannot clear a contact at a pinned end: every sample of
such a problem is flagged colliding.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from gpd_viz.collision import ExactChecker, SphereChecker  # noqa: E402
from gpd_viz.importers import load_problems  # noqa: E402
from gpd_viz.robot import Robot  # noqa: E402
from gpd_viz.scene import Scene  # noqa: E402
from gpd_viz.validity import check_problem  # noqa: E402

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
    # a sphere's index within its link, as the JSON lists it
    within = [int((robot.sphere_link[:s] == robot.sphere_link[s]).sum()) for s in range(len(robot.sphere_link))]

    def sphere(s: int) -> str:
        return f"{names[int(robot.sphere_link[s])]} sphere {within[s]}"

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


def false_alarms(scene: Scene, robot: Robot, goal) -> list[Contact]:
    """The contacts the spheres see at the pinned ends (start, resolved goal) of a problem pybullet passes."""
    checker = SphereChecker(scene, robot)
    q = torch.tensor(np.array([scene.start, goal]), dtype=robot.dtype)
    return [
        Contact(end, kind, depth, what)
        for end, found in zip(("start", "goal"), deepest_contacts(checker, q))
        for kind, (depth, what) in found.items()
        if depth > 0
    ]


class _Robots:
    """One Robot per set-up (finger opening, held objects)."""

    def __init__(self):
        self._cache: dict = {}

    def __call__(self, scene: Scene) -> Robot:
        key = (scene.robot.urdf, scene.robot.finger_opening, scene.robot.attached)
        if key not in self._cache:
            self._cache[key] = Robot(scene.robot.urdf, scene.robot.finger_opening, attached=scene.robot.attached)
        return self._cache[key]


def survey(path: Path, count: int, robots: _Robots) -> tuple[int, list[tuple[str, Contact]]]:
    """The first ``count`` valid problems of a set: how many were judged, and the flagged ends."""
    judged, flagged = 0, []
    for problem in load_problems(path):
        if judged == count:
            break
        robot = robots(problem.scene)
        with ExactChecker(problem.scene, robot) as exact:
            report = check_problem(problem.scene, exact)
        if not report.valid:
            continue
        judged += 1
        flagged += [(problem.name, c) for c in false_alarms(problem.scene, robot, report.goal)]
    return judged, flagged


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--count", type=int, default=30, help="valid problems per set")
    parser.add_argument("--sets", nargs="*", type=Path, default=[*DEFAULT_SETS, *BUNDLED])
    parser.add_argument("--show", type=int, default=3, help="deepest flagged ends printed per set")
    args = parser.parse_args()
    robots = _Robots()
    worst: tuple[float, str] = (0.0, "none")
    print(
        f"{'set':22s} {'valid':>5s} {'flagged':>7s} {'obstacle':>8s} {'self':>4s} {'starts':>6s} {'goals':>5s} "
        f"{'deepest (mm)':>12s}"
    )
    for path in args.sets:
        if not path.exists():
            print(f"{path}: not found, skipped")
            continue
        judged, flagged = survey(path, args.count, robots)

        def problems(kind: str | None = None, end: str | None = None, flagged=flagged) -> int:
            return len({name for name, c in flagged if kind in (None, c.kind) and end in (None, c.end)})

        deepest = max((c.depth for _, c in flagged), default=0.0)
        name = path.stem if path.is_file() else path.name
        print(
            f"{name:22s} {judged:5d} {problems():7d} {problems('obstacle'):8d} {problems('self'):4d} "
            f"{problems(end='start'):6d} {problems(end='goal'):5d} {deepest * 1000:12.2f}"
        )
        for problem, c in sorted(flagged, key=lambda f: -f[1].depth)[: args.show]:
            print(f"    {problem} {c.end}: {c.depth * 1000:.2f} mm, {c.kind}: {c.what}")
            if c.depth > worst[0]:
                worst = (c.depth, f"{problem} {c.end}, {c.kind}: {c.what}")
    print(f"worst: {worst[0] * 1000:.2f} mm, {worst[1]}")


if __name__ == "__main__":
    main()
