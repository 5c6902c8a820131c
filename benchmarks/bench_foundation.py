"""Foundation speed and agreement figures.

    python benchmarks/bench_foundation.py [--runs 30]

1. FK + sphere signed distance + backward for 32 x 50 configurations against a
   10-obstacle scene (4 boxes, 3 cylinders, 3 spheres): median ms.
2. The exact pybullet checker: microseconds per configuration (median of runs), and along free paths,
   check_path against its one-sample-at-a-time reference, in turns.
3. Sphere checker against pybullet on random configurations in the bundled scenes.
"""

from __future__ import annotations

import argparse
import statistics
import time
from functools import partial
from pathlib import Path

import numpy as np
import torch

from gpd_viz.collision import ExactChecker, SphereChecker, check_path_reference, compare_with_exact, densify
from gpd_viz.robot import READY, Robot
from gpd_viz.scene import Box, Cylinder, JointGoal, Scene, Sphere, load_scene

ROOT = Path(__file__).resolve().parents[1]


def ten_obstacles() -> Scene:
    yaw = (0.0, 0.0, 0.38268343, 0.92387953)
    obstacles = (
        Box("table", (0.6, 0.0, -0.02), (0, 0, 0, 1), (0.8, 1.4, 0.04)),
        Box("wall", (0.0, 0.7, 0.5), yaw, (1.0, 0.05, 1.0)),
        Box("shelf", (0.6, -0.4, 0.5), (0, 0, 0, 1), (0.3, 0.4, 0.02)),
        Box("crate", (0.5, 0.3, 0.1), yaw, (0.15, 0.1, 0.2)),
        Cylinder("can", (0.45, -0.1, 0.1), (0, 0, 0, 1), 0.05, 0.2),
        Cylinder("post", (-0.3, -0.5, 0.5), (0, 0, 0, 1), 0.04, 1.0),
        Cylinder("pipe", (0.4, 0.0, 0.9), (0.70710678, 0, 0, 0.70710678), 0.05, 1.0),
        Sphere("ball", (0.6, 0.2, 0.4), 0.06),
        Sphere("lamp", (0.2, -0.5, 0.8), 0.1),
        Sphere("orb", (-0.4, 0.3, 0.3), 0.08),
    )
    return Scene("ten", obstacles, READY, JointGoal(READY))


def median_ms(fn, runs: int) -> float:
    for _ in range(5):
        fn()
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=30)
    args = parser.parse_args()
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")

    robot = Robot()
    checker = SphereChecker(ten_obstacles(), robot, margin=0.0)
    g = torch.Generator().manual_seed(0)
    q = (robot.lower + (robot.upper - robot.lower) * torch.rand(32, 50, 7, generator=g)).requires_grad_(True)

    def cost_and_grad() -> None:
        cost = (-checker.obstacle_distance(q)).clamp_min(0).sum()
        (grad,) = torch.autograd.grad(cost, q)

    def fk_only() -> None:
        robot.spheres(q).sum().backward()

    print(
        f"FK + sphere SDF + backward, 32 x 50 configs, {checker.shapes.count} obstacles, "
        f"{len(robot.sphere_radii)} spheres: {median_ms(cost_and_grad, args.runs):.2f} ms (median of {args.runs})"
    )
    print(f"  of which FK + spheres + backward: {median_ms(fk_only, args.runs):.2f} ms")

    scene = load_scene(ROOT / "scenes" / "dresser.json")
    with ExactChecker(scene) as exact:
        configs = (robot.lower + (robot.upper - robot.lower) * torch.rand(2000, 7, generator=g)).numpy()
        per_config = []
        for _ in range(5):
            t = time.perf_counter()
            for row in configs:
                exact.config_problem(row)
            per_config.append((time.perf_counter() - t) / len(configs) * 1e6)
        print(
            f"exact checker (dresser, {len(scene.obstacles)} obstacles): {statistics.median(per_config):.0f} us/config "
            "(median of 5 x 2000)"
        )
        rng = np.random.default_rng(0)
        paths: list[np.ndarray] = []
        while len(paths) < 60:  # free paths: every sample is checked, none stops a check early
            path = np.linspace(READY, np.array(READY) + rng.normal(0, 0.4, 7), 50)
            if exact.check_path(path).valid:
                paths.append(path)
        samples = sum(len(densify(p)[0]) for p in paths)
        times: dict[str, list[float]] = {"check_path": [], "reference": []}
        for _ in range(5):
            for name, check in (("check_path", exact.check_path), ("reference", partial(check_path_reference, exact))):
                t = time.perf_counter()
                for path in paths:
                    check(path)
                times[name].append((time.perf_counter() - t) / samples * 1e6)
        fast, slow = statistics.median(times["check_path"]), statistics.median(times["reference"])
        print(
            f"check_path along {len(paths)} free paths ({samples} samples): {fast:.1f} us/sample, "
            f"the reference {slow:.1f} ({slow / fast:.2f}x; medians of 5, in turns)"
        )

    for name in ("dresser", "tabletop", "cubby"):
        scene = load_scene(ROOT / "scenes" / f"{name}.json")
        configs = robot.lower + (robot.upper - robot.lower) * torch.rand(3000, 7, generator=g)
        c = compare_with_exact(scene, robot, configs)
        exact_hit, sphere_hit, exact_self, sphere_self = (
            c["exact_obstacle"],
            c["sphere_obstacle"],
            c["exact_self"],
            c["sphere_self"],
        )
        free = ~exact_hit
        print(
            f"{name:9s} obstacles: agree {np.mean(exact_hit == sphere_hit):.1%}, pybullet hits {exact_hit.mean():.1%}, "
            f"missed by spheres {np.sum(exact_hit & ~sphere_hit)}, "
            f"false alarms {np.mean(sphere_hit[free]):.1%} of free; "
            f"self: agree {np.mean(exact_self == sphere_self):.1%}, missed {np.sum(exact_self & ~sphere_self)}"
        )


if __name__ == "__main__":
    main()
