"""Scene families beyond MπNets': bookshelves, open boxes and cluttered tables all around the robot.

They widen the training distribution toward the kinds of scenes the public MotionBenchMaker sets show
(shelves with cans, a box to reach into, a table of tall objects to pick among), drawn at random from
ranges of their own: no benchmark problem is copied. Unlike the MπNets families, which face the robot,
these stand at any heading around the base and at heights from below the base to shoulder level, and
their targets include side grasps of standing cans (hand horizontal, fingers around the can).

Each family returns obstacles and candidate hand targets, as the families of :mod:`.scenegen`; a
target's ``region`` is its shelf, box quadrant or table half.
"""

from __future__ import annotations

import numpy as np

from ..scene import Cylinder, Obstacle
from .placing import GRASP_DEPTH, Target, box, down, ry, rz, side

# Families are drawn for the Panda; .workspace carries them over to another arm.
SHOULDER = np.array([0.0, 0.0, 0.333])  # the Panda's second joint: reach is measured from here
REACH = 0.85  # m from the shoulder to the hand frame, a little short of the arm's full stretch


def _reachable(position: np.ndarray) -> bool:
    return 0.25 < np.linalg.norm(position - SHOULDER) < REACH


def _can(name: str, x: float, y: float, floor: float, radius: float, height: float) -> Cylinder:
    return Cylinder(name, (float(x), float(y), float(floor + height / 2)), (0.0, 0.0, 0.0, 1.0), radius, height)


def _side_grasps(rng: np.random.Generator, center: np.ndarray, heading: float, region: int, count: int) -> list[Target]:
    """Hands reaching a standing can's centre ``center`` horizontally, about along ``heading``, from a few
    centimetres in front of the grasp to the grasp itself."""
    targets = []
    for _ in range(count):
        h = heading + rng.uniform(-0.5, 0.5)
        hand = side(h, fingers_vertical=rng.random() < 0.2)
        standoff = rng.uniform(0.0, 0.06)
        position = center - (GRASP_DEPTH + standoff) * hand[:, 2]
        if _reachable(position):
            targets.append(Target(position, hand, region))
    return targets


def bookshelf(rng: np.random.Generator) -> tuple[list[Obstacle], list[Target]]:
    """A shelf unit of 2-4 boards at any heading, cans standing on the boards; targets are side grasps
    of the cans and reaches into the empty shelf space."""
    heading = rng.uniform(-2.6, 2.6)  # direction of the shelf from the base
    width, depth = rng.uniform(0.7, 1.3), rng.uniform(0.25, 0.45)
    front = rng.uniform(0.45, 0.75)
    t = rng.uniform(0.015, 0.04)
    boards = int(rng.integers(2, 5))
    bottom = rng.uniform(-0.2, 0.3)
    gaps = rng.uniform(0.22, 0.38, boards - 1)
    levels = bottom + np.concatenate([[0.0], np.cumsum(gaps)])  # board heights
    top = levels[-1]
    rot = rz(heading)
    # shelf frame: x from the front face into the shelf, y along its width; origin at the front, mid-width
    origin = rot @ np.array([front, 0.0, 0.0])

    def world(p) -> np.ndarray:
        return origin + rot @ np.asarray(p, dtype=float)

    obstacles: list[Obstacle] = [
        box(f"board{k}", world((depth / 2, 0.0, z)), (depth, width, t), heading) for k, z in enumerate(levels)
    ]
    height = top - bottom + t
    for name, y in (("side_left", width / 2), ("side_right", -width / 2)):
        obstacles.append(box(name, world((depth / 2, y, bottom + height / 2 - t / 2)), (depth, t, height), heading))
    if rng.random() < 0.7:
        obstacles.append(box("back", world((depth, 0.0, bottom + height / 2 - t / 2)), (t, width, height), heading))
    if top + 0.5 < 1.2 and rng.random() < 0.3:  # something standing on the top board
        obstacles.append(
            box("top_object", world((depth / 2, rng.uniform(-0.3, 0.3) * width, top + 0.1)), (0.2, 0.2, 0.2), heading)
        )
    targets: list[Target] = []
    for k in range(int(rng.integers(1, 6))):
        level = int(rng.integers(boards - 1))
        floor = levels[level] + t / 2
        clear = gaps[level] - t
        radius, h = rng.uniform(0.02, 0.04), rng.uniform(0.08, min(0.22, clear - 0.04))
        x, y = rng.uniform(0.08, depth - 0.06), rng.uniform(-width / 2 + 0.1, width / 2 - 0.1)
        p = world((x, y, floor))
        obstacles.append(_can(f"can{k}", p[0], p[1], floor, radius, h))
        centre = np.array([p[0], p[1], floor + h / 2])
        targets += _side_grasps(rng, centre, heading, level, 6)
    for _ in range(20):  # reaches into the open shelf space, between the cans
        level = int(rng.integers(boards - 1))
        z = levels[level] + rng.uniform(0.06, gaps[level] - 0.06)
        p = world((rng.uniform(0.05, depth * 0.6), rng.uniform(-width / 2 + 0.12, width / 2 - 0.12), z))
        hand = side(heading + rng.uniform(-0.4, 0.4), fingers_vertical=rng.random() < 0.5)
        position = p - GRASP_DEPTH * hand[:, 2]
        if _reachable(position):
            targets.append(Target(position, hand, level))
    return obstacles, targets


def open_box(rng: np.random.Generator) -> tuple[list[Obstacle], list[Target]]:
    """An open-topped box beside or below the base, sometimes with its lid swung open, 0-3 objects inside;
    targets reach down into it (by quadrant) or take a can from the side over the rim."""
    heading = rng.uniform(-2.8, 2.8)
    lx, ly = rng.uniform(0.35, 0.7), rng.uniform(0.35, 0.7)
    wall_h = rng.uniform(0.12, 0.45)
    distance = rng.uniform(0.3, 0.5) + lx / 2  # base to the box centre
    floor = rng.uniform(-0.4, 0.2)
    t = rng.uniform(0.015, 0.04)
    rot = rz(heading + rng.uniform(-0.4, 0.4))
    yaw = float(np.arctan2(rot[1, 0], rot[0, 0]))
    centre = np.array([distance * np.cos(heading), distance * np.sin(heading), floor])

    def world(p) -> np.ndarray:
        return centre + rot @ np.asarray(p, dtype=float)

    z = wall_h / 2
    obstacles: list[Obstacle] = [
        box("base", world((0.0, 0.0, -t / 2)), (lx + 2 * t, ly + 2 * t, t), yaw),
        box("side_front", world((-lx / 2 - t / 2, 0.0, z)), (t, ly + 2 * t, wall_h), yaw),
        box("side_back", world((lx / 2 + t / 2, 0.0, z)), (t, ly + 2 * t, wall_h), yaw),
        box("side_left", world((0.0, ly / 2 + t / 2, z)), (lx, t, wall_h), yaw),
        box("side_right", world((0.0, -ly / 2 - t / 2, z)), (lx, t, wall_h), yaw),
    ]
    if rng.random() < 0.5:  # a lid hinged on the far edge, swung open by 70-110 degrees
        angle = np.deg2rad(rng.uniform(70.0, 110.0))
        lid_rot = rot @ ry(-angle)
        hinge = world((lx / 2 + t, 0.0, wall_h))
        lid_centre = hinge + lid_rot @ np.array([-(lx + 2 * t) / 2, 0.0, t / 2])
        obstacles.append(box("lid", lid_centre, (lx + 2 * t, ly + 2 * t, t), rotation=lid_rot))
    targets: list[Target] = []
    for k in range(int(rng.integers(0, 4))):
        x, y = rng.uniform(-lx / 2 + 0.06, lx / 2 - 0.06), rng.uniform(-ly / 2 + 0.06, ly / 2 - 0.06)
        p = world((x, y, 0.0))
        radius, h = rng.uniform(0.02, 0.04), rng.uniform(0.06, min(0.25, wall_h + 0.1))
        obstacles.append(_can(f"can{k}", p[0], p[1], floor, radius, h))
        if h > wall_h + 0.04:  # it stands above the rim: a side grasp reaches it
            targets += _side_grasps(rng, np.array([p[0], p[1], floor + wall_h + 0.02]), heading, 4, 4)
    for _ in range(40):
        x, y = rng.uniform(-lx / 2 + 0.05, lx / 2 - 0.05), rng.uniform(-ly / 2 + 0.05, ly / 2 - 0.05)
        p = world((x, y, rng.uniform(0.02, 0.12))) + np.array([0.0, 0.0, GRASP_DEPTH])
        if _reachable(p):
            targets.append(
                Target(p, down(yaw + rng.choice([0.0, np.pi / 2]) + rng.uniform(-0.3, 0.3)), 2 * (x > 0) + (y > 0))
            )
    return obstacles, targets


def table_pick(rng: np.random.Generator) -> tuple[list[Obstacle], list[Target]]:
    """A table on legs at any heading, cans among tall boxes and cylinders; targets are side grasps of the
    cans and top-down reaches to free spots, by table half."""
    heading = rng.uniform(-2.8, 2.8)
    depth, width = rng.uniform(0.5, 0.9), rng.uniform(1.0, 2.0)
    near = rng.uniform(0.25, 0.45)
    height = rng.uniform(-0.15, 0.35)
    t = 0.04
    rot = rz(heading)
    origin = rot @ np.array([near, 0.0, 0.0])  # table frame: x away from the robot, origin at the near edge

    def world(p) -> np.ndarray:
        return origin + rot @ np.asarray(p, dtype=float)

    obstacles: list[Obstacle] = [box("table_top", world((depth / 2, 0.0, height - t / 2)), (depth, width, t), heading)]
    leg = height + 0.7  # the legs reach a floor 0.7 m below the base
    for name, (x, y) in {
        "leg_near_left": (0.05, width / 2 - 0.05),
        "leg_near_right": (0.05, -width / 2 + 0.05),
        "leg_far_left": (depth - 0.05, width / 2 - 0.05),
        "leg_far_right": (depth - 0.05, -width / 2 + 0.05),
    }.items():
        obstacles.append(box(name, world((x, y, height - t - leg / 2)), (0.05, 0.05, leg), heading))
    spots: list[tuple[float, float, float]] = []  # table-frame x, y and footprint radius of each object

    def free_spot(radius: float) -> tuple[float, float] | None:
        for _ in range(30):
            x, y = rng.uniform(0.08, depth - 0.08), rng.uniform(-width / 2 + 0.08, width / 2 - 0.08)
            if all(np.hypot(x - sx, y - sy) > radius + sr + 0.1 for sx, sy, sr in spots):
                return x, y
        return None

    targets: list[Target] = []
    for k in range(int(rng.integers(3, 9))):
        kind = rng.random()
        if kind < 0.4:  # a can to pick
            radius, h = rng.uniform(0.02, 0.04), rng.uniform(0.08, 0.2)
        elif kind < 0.7:  # a tall thin panel or post
            size = (rng.uniform(0.02, 0.2), rng.uniform(0.02, 0.2), rng.uniform(0.2, 0.45))
            radius = float(np.hypot(size[0], size[1])) / 2
        else:  # a tall cylinder
            radius, h = rng.uniform(0.03, 0.08), rng.uniform(0.15, 0.4)
        spot = free_spot(radius)
        if spot is None:
            continue
        spots.append((*spot, radius))
        p = world((spot[0], spot[1], 0.0))
        if 0.4 <= kind < 0.7:
            obstacles.append(
                box(f"object{k}", (p[0], p[1], height + size[2] / 2), size, heading + rng.uniform(-1.5, 1.5))
            )
            continue
        obstacles.append(_can(f"object{k}", p[0], p[1], height, radius, h))
        if kind < 0.4:
            targets += _side_grasps(rng, np.array([p[0], p[1], height + h / 2]), heading, int(spot[1] > 0), 6)
    for _ in range(40):
        spot = free_spot(0.04)
        if spot is None:
            continue
        p = world((spot[0], spot[1], height + rng.uniform(0.02, 0.12))) + np.array([0.0, 0.0, GRASP_DEPTH])
        if _reachable(p):
            targets.append(Target(p, down(rng.uniform(-np.pi, np.pi)), int(spot[1] > 0)))
    return obstacles, targets


WIDE_SCENES = {"bookshelf": bookshelf, "box": open_box, "table_pick": table_pick}  # family -> its scene maker
WIDE_FAMILIES = tuple(WIDE_SCENES)
