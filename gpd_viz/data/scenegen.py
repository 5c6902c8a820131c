"""MπNets-style procedural scenes: tabletop, cubby (and its merged variant), dresser.

All in the robot base frame (the Panda's base at the origin, z up), drawn for the Panda and carried
over to another arm's shoulder, reach and grasp depth by :mod:`.workspace`. Each family
returns obstacles and candidate end-effector targets (hand poses, gripper
pointing into the work); :func:`make_problem` turns targets into a start and a
goal with collision-free IK, or uses "neutral" configurations near the ready pose,
so that problems mix task-to-task, neutral-to-task and task-to-neutral motions.
Sizes and placement ranges follow the MπNets data pipeline (Fishman et al. 2022).

The ``*_hard`` families are the same scenes made tighter (narrower, deeper cubby
cells; deeper dressers with drawers pulled out less; more and taller objects on
the table), and their problems are always task-to-task between two different
regions (cubby cells, open drawers, table halves). Their random draws are the
same calls as the plain families', so the plain families are unchanged. The wide
families (:mod:`.wide_families`: bookshelf, box, table_pick) stand all around the robot.
"""

from __future__ import annotations

import numpy as np
import torch

from ..collision import ExactChecker
from ..ik import IKOptions, solve_batch
from ..robot import READY, Robot
from ..scene import Cylinder, JointGoal, Obstacle, RobotSetup, Scene
from .placing import GRASP_DEPTH, Target, box, down, quat, rz
from .wide_families import WIDE_FAMILIES, WIDE_SCENES
from .workspace import Workspace, carry_over, setup_workspace

FAMILIES = ("tabletop", "cubby", "merged_cubby", "dresser")
HARD_FAMILIES = ("tabletop_hard", "cubby_hard", "merged_cubby_hard", "dresser_hard")
ALL_FAMILIES = FAMILIES + HARD_FAMILIES + WIDE_FAMILIES


# ----------------------------------------------------------------------------- families


def tabletop(rng: np.random.Generator, hard: bool = False) -> tuple[list[Obstacle], list[Target]]:
    """A table in front of the robot, optionally a side table (L shape), 3-14 objects on top
    (``hard``: 15-25 objects up to 0.45 m tall, packed closer)."""
    height = 0.0 if rng.random() < 0.35 else rng.uniform(0.0, 0.4)
    thickness = 0.02
    depth, width = rng.uniform(0.7, 1.0), rng.uniform(1.2, 1.8)
    near = rng.uniform(0.25, 0.35)
    surfaces = [(near, near + depth, -width / 2, width / 2)]  # x0, x1, y0, y1 of each table top
    if rng.random() < 0.5:
        side = rng.choice([-1.0, 1.0])
        y0 = side * width / 2
        y1 = side * (width / 2 + rng.uniform(0.5, 0.8))
        surfaces.append((-0.4, near + depth * 0.5, min(y0, y1), max(y0, y1)))
    obstacles: list[Obstacle] = []
    for k, (x0, x1, y0, y1) in enumerate(surfaces):
        obstacles.append(
            box(f"table{k}", ((x0 + x1) / 2, (y0 + y1) / 2, height - thickness / 2), (x1 - x0, y1 - y0, thickness))
        )
    footprints: list[tuple[float, float, float]] = []  # x, y, radius of each object on the table
    spacing, tallest = (0.12, 0.45) if hard else (0.18, 0.35)
    for k in range(rng.integers(*((15, 26) if hard else (3, 15)))):
        for _ in range(50):  # rejection sampling for free, reachable spots
            x0, x1, y0, y1 = surfaces[rng.integers(len(surfaces))]
            x, y = rng.uniform(x0 + 0.05, x1 - 0.05), rng.uniform(y0 + 0.05, y1 - 0.05)
            reach = np.hypot(x, y)
            if 0.3 < reach < 0.85 and all(np.hypot(x - fx, y - fy) > fr + spacing for fx, fy, fr in footprints):
                break
        else:
            continue
        if rng.random() < 0.3:
            radius, h = rng.uniform(0.05, 0.15), rng.uniform(0.05, tallest)
            obstacles.append(
                Cylinder(
                    f"object{k}",
                    (float(x), float(y), float(height + h / 2)),
                    (0.0, 0.0, 0.0, 1.0),
                    float(radius),
                    float(h),
                )
            )
            footprints.append((x, y, radius))
        else:
            sx, sy, sz = rng.uniform(0.05, 0.15), rng.uniform(0.05, 0.15), rng.uniform(0.05, tallest)
            obstacles.append(box(f"object{k}", (x, y, height + sz / 2), (sx, sy, sz), rng.uniform(-np.pi, np.pi)))
            footprints.append((x, y, np.hypot(sx, sy) / 2))
    targets = []
    for _ in range(40):
        x0, x1, y0, y1 = surfaces[rng.integers(len(surfaces))]
        x, y = rng.uniform(x0 + 0.05, x1 - 0.05), rng.uniform(y0 + 0.05, y1 - 0.05)
        if not 0.3 < np.hypot(x, y) < 0.8 or any(np.hypot(x - fx, y - fy) < fr + 0.08 for fx, fy, fr in footprints):
            continue
        z = height + rng.uniform(0.01, 0.12) + GRASP_DEPTH
        targets.append(Target(np.array([x, y, z]), down(rng.uniform(-np.pi, np.pi)), int(y > 0)))
    return obstacles, targets


def cubby(rng: np.random.Generator, merged: bool = False, hard: bool = False) -> tuple[list[Obstacle], list[Target]]:
    """A 2x2 cubby in front of the robot (or 2x1 when ``merged``: no vertical divider).

    ``hard``: 0.8 m instead of 1.4 m wide, cells 0.2-0.25 m tall, 0.3-0.7 m deep, targets deeper inside.
    """
    half, low, high, mid = (0.4, 0.25, 0.7, 0.475) if hard else (0.7, 0.2, 0.7, 0.45)
    left, right = half + rng.uniform(-0.1, 0.1), -half + rng.uniform(-0.1, 0.1)
    bottom, top = low + rng.uniform(-0.1, 0.1), high + rng.uniform(-0.1, 0.1)
    if hard:  # the cells' height stays 0.2-0.25 m
        top = bottom + 0.45 + abs(top - high) / 2
    shelf = mid + rng.uniform(-0.1, 0.1)
    shelf = float(np.clip(shelf, bottom + 0.2, top - 0.2) if hard else np.clip(shelf, bottom + 0.15, top - 0.15))
    front, depth = 0.55 + rng.uniform(-0.1, 0.1), (0.5 if hard else 0.35) + rng.uniform(-0.2, 0.2)
    depth = max(depth, 0.2)
    x_range = (front + 0.3 * depth, front + 0.7 * depth) if hard else (front - 0.05, front + depth * 0.5)
    t = 0.02 + rng.uniform(-0.01, 0.01)
    yaw = np.deg2rad(rng.uniform(-10.0, 10.0))
    back = front + depth
    width, height, cx, cy = left - right, top - bottom, front + depth / 2, (left + right) / 2
    parts = [  # (name, center, size) in the cubby frame before the yaw
        ("bottom", (cx, cy, bottom), (depth, width, t)),
        ("top", (cx, cy, top), (depth, width, t)),
        ("shelf", (cx, cy, shelf), (depth, width, t)),
        ("left", (cx, left, (bottom + top) / 2), (depth, t, height)),
        ("right", (cx, right, (bottom + top) / 2), (depth, t, height)),
        ("back", (back, cy, (bottom + top) / 2), (t, width, height)),
    ]
    if not merged:
        parts.append(("divider", (cx, cy, (bottom + top) / 2), (depth, t, height)))
    rot = rz(yaw)
    obstacles = [box(name, rot @ np.array(c), s, yaw) for name, c, s in parts]
    cells_y = [(right, left)] if merged else [(right, cy), (cy, left)]
    cells_z = [(bottom, shelf), (shelf, top)]
    targets = []
    forward = rot @ np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # Ry(90 deg): hand z -> cubby +x
    for _ in range(40):
        cy_k, cz_k = rng.integers(len(cells_y)), rng.integers(2)
        (y0, y1), (z0, z1) = cells_y[cy_k], cells_z[cz_k]
        if z1 - z0 < 0.12:
            continue
        x = rng.uniform(*x_range)
        y = rng.uniform(y0 + 0.08, y1 - 0.08)
        z = rng.uniform(z0 + 0.06, z1 - 0.06)
        roll = rng.choice([0.0, np.pi / 2])
        c, s = np.cos(roll), np.sin(roll)
        hand = forward @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        targets.append(Target(rot @ np.array([x, y, z]) - GRASP_DEPTH * hand[:, 2], hand, int(2 * cz_k + cy_k)))
    return obstacles, targets


def _split(rng: np.random.Generator, y0: float, y1: float, z0: float, z1: float, minimum: float) -> list[tuple]:
    """Recursive random splits of a front face into drawer cells no smaller than ``minimum``."""
    can_y, can_z = y1 - y0 >= 2 * minimum, z1 - z0 >= 2 * minimum
    if not (can_y or can_z) or rng.random() < 0.2:
        return [(y0, y1, z0, z1)]
    if can_y and (not can_z or rng.random() < 0.5):
        m = rng.uniform(y0 + minimum, y1 - minimum)
        return _split(rng, y0, m, z0, z1, minimum) + _split(rng, m, y1, z0, z1, minimum)
    m = rng.uniform(z0 + minimum, z1 - minimum)
    return _split(rng, y0, y1, z0, m, minimum) + _split(rng, y0, y1, m, z1, minimum)


def dresser(rng: np.random.Generator, hard: bool = False) -> tuple[list[Obstacle], list[Target]]:
    """A dresser facing the robot, drawers by recursive splits, one or two drawers open.

    ``hard``: 0.35-0.55 m deep, always two drawers open, each pulled out 30-60 % of its depth.
    """
    width, depth = 1.0 + rng.uniform(-0.2, 0.2), (0.45 if hard else 0.3) + rng.uniform(-0.1, 0.1)
    height = 0.7 + rng.uniform(-0.15, 0.15)
    distance = 0.65 + rng.uniform(-0.1, 0.1)
    yaw = rng.uniform(-np.pi / 3, np.pi / 3)  # direction of the dresser from the robot
    t = 0.02
    # Dresser frame: x from its front (toward the robot) to its back, y along its width.
    parts = [
        ("top", (depth / 2, 0.0, height - t / 2), (depth, width, t)),
        ("left", (depth / 2, width / 2 - t / 2, height / 2), (depth, t, height)),
        ("right", (depth / 2, -width / 2 + t / 2, height / 2), (depth, t, height)),
        ("back", (depth - t / 2, 0.0, height / 2), (t, width, height)),
    ]
    cells = _split(rng, -width / 2 + t, width / 2 - t, 0.0, height - t, 0.3)
    open_cells = set(
        rng.choice(len(cells), size=min(len(cells), rng.integers(2 if hard else 1, 3)), replace=False).tolist()
    )
    drawers_open = []
    for k, (y0, y1, z0, z1) in enumerate(cells):
        gap = 0.005
        w, h, cy, cz = y1 - y0 - 2 * gap, z1 - z0 - 2 * gap, (y0 + y1) / 2, (z0 + z1) / 2
        if k not in open_cells:
            parts.append((f"drawer{k}", (depth / 2, cy, cz), (depth - t, w, h)))
            continue
        out = rng.uniform(*((0.3, 0.6) if hard else (0.5, 0.95))) * (depth - t)  # how far the drawer is pulled out
        x0, d = -out, depth - t  # drawer box spans x in [x0, x0 + d]
        wall, wall_h = 0.015, min(h, 0.15)  # a pulled-out drawer is a shallow open box
        wz = z0 + gap + wall_h / 2
        parts += [
            (f"drawer{k}_bottom", (x0 + d / 2, cy, z0 + gap + wall / 2), (d, w, wall)),
            (f"drawer{k}_front", (x0 + wall / 2, cy, wz), (wall, w, wall_h)),
            (f"drawer{k}_back", (x0 + d - wall / 2, cy, wz), (wall, w, wall_h)),
            (f"drawer{k}_left", (x0 + d / 2, y1 - gap - wall / 2, wz), (d, wall, wall_h)),
            (f"drawer{k}_right", (x0 + d / 2, y0 + gap + wall / 2, wz), (d, wall, wall_h)),
        ]
        drawers_open.append(
            (x0 + wall, x0 + min(d, out + 0.05) - wall, y0 + gap + wall, y1 - gap - wall, z0 + gap + wall)
        )
    # Dresser frame to world: x points away from the robot along `yaw`, front at `distance`.
    rot = rz(yaw)
    origin = rot @ np.array([distance, 0.0, 0.0])

    def to_world(p) -> np.ndarray:
        return origin + rot @ np.array(p)

    obstacles = [box(name, to_world(c), s, yaw) for name, c, s in parts]
    targets = []
    for _ in range(40):
        region = rng.integers(len(drawers_open))
        x0, x1, y0, y1, z_floor = drawers_open[region]
        if x1 - x0 < 0.06 or y1 - y0 < 0.1:
            continue
        p = (rng.uniform(x0 + 0.03, x1 - 0.03), rng.uniform(y0 + 0.04, y1 - 0.04), z_floor + rng.uniform(0.01, 0.1))
        targets.append(
            Target(to_world(p) + np.array([0.0, 0.0, GRASP_DEPTH]), down(rng.uniform(-np.pi, np.pi)), int(region))
        )
    return obstacles, targets


def family_scene(
    family: str, rng: np.random.Generator, workspace: Workspace | None = None
) -> tuple[list[Obstacle], list[Target]]:
    """Obstacles and hand targets of one scene of ``family``, carried over to ``workspace`` (default: the
    Panda's, where the families are drawn; :mod:`.workspace`)."""
    base, hard = family.removesuffix("_hard"), family.endswith("_hard")
    if family not in ALL_FAMILIES:
        raise ValueError(f"unknown scene family {family!r}; expected one of {', '.join(ALL_FAMILIES)}")
    if family in WIDE_SCENES:
        drawn = WIDE_SCENES[family](rng)
    elif base == "tabletop":
        drawn = tabletop(rng, hard)
    elif base in ("cubby", "merged_cubby"):
        drawn = cubby(rng, merged=base == "merged_cubby", hard=hard)
    else:
        drawn = dresser(rng, hard)
    return drawn if workspace is None else carry_over(*drawn, workspace)


# ----------------------------------------------------------------------------- problems


def neutral(rng: np.random.Generator, ready: tuple[float, ...] = READY) -> tuple[float, ...]:
    """The ready pose (:attr:`Robot.ready`) plus U(0, 0.25) rad per joint."""
    return tuple(float(v) for v in np.array(ready) + rng.uniform(0.0, 0.25, len(ready)))


def solve_targets(
    targets: list[Target], checker: ExactChecker, rng: np.random.Generator, count: int, seeds_per_target: int = 12
) -> list[tuple[tuple[float, ...], Target]]:
    """Collision-free IK solutions (nearest the ready pose) for up to ``count`` targets, each with its target.

    All targets are solved in one IK batch in float64, then rounded to float32: float32 iterations drift
    apart by up to 1e-5 rad between CPUs' kernels, and so would the decisions taken on them (which seed
    converged, which solution is nearest, which collides); in float64 the drift is far below float32's
    rounding, so the same seed gives the same problem on any CPU. Solutions are then judged by the exact
    checker.
    """
    if not targets:
        return []
    robot = Robot.of(checker.robot.setup, dtype=torch.float64)
    order = rng.permutation(len(targets))
    positions = torch.tensor(np.array([targets[k].position for k in order]), dtype=robot.dtype)
    quats = torch.tensor([quat(targets[k].rotation) for k in order], dtype=robot.dtype)
    ready = torch.tensor(robot.ready, dtype=robot.dtype)
    seeds = ready.expand(len(order), 1, robot.dof)
    generator = torch.Generator().manual_seed(int(rng.integers(2**31)))
    options = IKOptions(num_seeds=seeds_per_target)
    q, done = solve_batch(robot, positions, quats, seeds=seeds, generator=generator, options=options)
    out = []
    for target, solutions, converged in zip(order, q, done):
        candidates = solutions[converged]
        for k in (candidates - ready).abs().sum(-1).argsort().tolist():
            config = tuple(float(v) for v in candidates[k].float())  # what a problem stores, and is judged
            if checker.config_problem(config) is None:
                out.append((config, targets[target]))
                break
        if len(out) == count:
            break
    return out


def task_configs(
    targets: list[Target], checker: ExactChecker, rng: np.random.Generator, count: int, seeds_per_target: int = 12
) -> list[tuple[float, ...]]:
    """The configurations of :func:`solve_targets`."""
    return [config for config, _ in solve_targets(targets, checker, rng, count, seeds_per_target)]


KINDS = ("task_task", "neutral_task", "task_neutral")  # motions in the data: between tasks, from / to neutral


def endpoints(kind: str, task_a, task_b, home) -> tuple:
    """(start, goal) of a problem of ``kind`` from two task configurations and a neutral one."""
    return {"task_task": (task_a, task_b), "neutral_task": (home, task_a), "task_neutral": (task_a, home)}[kind]


def tasks_in_two_regions(
    targets: list[Target], checker: ExactChecker, rng: np.random.Generator
) -> list[tuple[float, ...]]:
    """Two task configurations from two different regions (in random order of region pairs), or []."""
    regions = rng.permutation(sorted({t.region for t in targets}))
    for i, a in enumerate(regions):
        for b in regions[i + 1 :]:
            pair = [task_configs([t for t in targets if t.region == r], checker, rng, 1) for r in (a, b)]
            if all(pair):
                return [pair[0][0], pair[1][0]]
    return []


def make_problem(
    family: str,
    seed: int,
    name: str | None = None,
    finger_opening: float = 0.04,
    max_tries: int = 20,
    robot: RobotSetup | None = None,
) -> Scene:
    """One scene of ``family`` with a valid start and goal, deterministic in ``seed``, for ``robot`` (default:
    the Panda at ``finger_opening``).

    Hard families' problems are task-to-task between two regions (:func:`tasks_in_two_regions`).
    """
    rng = np.random.default_rng(seed)
    setup = robot or RobotSetup(None, finger_opening)
    arm = Robot.of(setup)
    ready = arm.ready
    for _ in range(max_tries):
        obstacles, targets = family_scene(family, rng, setup_workspace(setup))
        scene = Scene(name or f"{family}_{seed}", tuple(obstacles), ready, JointGoal(ready), setup)
        with ExactChecker(scene, arm) as checker:
            if family in HARD_FAMILIES:
                kind, tasks = "task_task", tasks_in_two_regions(targets, checker, rng)
            else:
                kind = rng.choice(KINDS)
                tasks = task_configs(targets, checker, rng, 2 if kind == "task_task" else 1)
            if len(tasks) < (2 if kind == "task_task" else 1):
                continue
            homes = (neutral(rng, ready) for _ in range(10))
            home = next((q for q in homes if checker.config_problem(q) is None), None)
            if home is None and kind != "task_task":
                continue
            start, goal = endpoints(kind, tasks[0], tasks[-1], home)
            return Scene(scene.name, scene.obstacles, start, JointGoal(goal), scene.robot)
    raise RuntimeError(f"{family} seed {seed}: no valid start and goal after {max_tries} scenes")
