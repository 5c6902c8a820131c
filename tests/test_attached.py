"""Objects held in the hand are part of the robot: for the exact checker, the spheres and the costs."""

import numpy as np
import torch

from gpd_viz._silence import import_pybullet
from gpd_viz.collision import ExactChecker, SphereChecker
from gpd_viz.costs import PRESETS, guide_costs
from gpd_viz.robot import READY, Robot, box_spheres
from gpd_viz.scene import Attached, Box, JointGoal, RobotSetup, Scene

FLOOR = Box("floor", (0.6, 0.0, -0.03), (0, 0, 0, 1), (0.8, 1.0, 0.06))  # clear of the base


def scene_holding(length: float) -> Scene:
    """The ready pose above a floor slab, holding a rod along the hand's z axis (down, at the ready pose)."""
    rod = Box("rod", (0.0, 0.0, 0.1 + length / 2), (0, 0, 0, 1), (0.03, 0.03, length))
    return Scene("holding", (FLOOR,), READY, JointGoal(READY), RobotSetup(attached=(Attached("panda_hand", rod),)))


def test_box_spheres_cover_the_box():
    box = Box("b", (0.1, -0.2, 0.3), (0.2, 0.3, -0.1, 0.927), (0.04, 0.1, 0.25))
    centers, radius = box_spheres(box)
    rng = np.random.default_rng(0)
    local = (rng.random((5000, 3)) - 0.5) * np.array(box.size)
    x, y, z, w = np.array(box.quaternion_xyzw) / np.linalg.norm(box.quaternion_xyzw)
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    points = local @ rotation.T + np.array(box.position)
    gaps = np.linalg.norm(points[:, None] - np.array(centers)[None], axis=-1).min(1)
    assert gaps.max() <= radius + 1e-9
    assert len(centers) == 1 * 3 * 7  # cells of at most the shortest edge


def test_held_spheres_line_up_with_their_links_and_radii():
    """Robot.spheres lists the held object's centres where sphere_link, sphere_local and sphere_radii do."""
    robot = Robot(dtype=torch.float64, attached=scene_holding(0.3).robot.attached)
    q = torch.tensor(READY, dtype=torch.float64) + 0.2
    links = robot.link_transforms(q)
    expected = torch.stack(
        [links[k, :3, :3] @ local + links[k, :3, 3] for k, local in zip(robot.sphere_link.tolist(), robot.sphere_local)]
    )
    assert torch.allclose(robot.spheres(q), expected, atol=1e-12)
    assert (robot.sphere_radii == robot.sphere_radii.max()).sum() >= 1  # the rod's spheres are among them


def test_a_long_held_rod_hits_the_floor_and_a_short_one_does_not():
    for length, hits in ((0.6, True), (0.1, False)):
        scene = scene_holding(length)
        with ExactChecker(scene) as exact:
            problem = exact.collision(np.array(READY))
            if hits:
                assert problem.startswith("held object 'rod' collides with obstacle 'floor'"), problem
            else:
                assert problem is None
        robot = Robot(attached=scene.robot.attached)
        assert robot.sphere_radii.shape[0] > 50  # the rod's spheres come after the arm's
        assert bool(SphereChecker(scene, robot).in_collision(torch.tensor(READY))) == hits
    # without the rod, the same pose is free
    bare = Scene("bare", (FLOOR,), READY, JointGoal(READY))
    with ExactChecker(bare) as exact:
        assert exact.collision(np.array(READY)) is None


def test_held_rod_swung_into_the_arm_is_a_collision():
    scene = scene_holding(0.6)
    q = np.array(READY)
    q[5] = 0.3  # wrist bent: the rod points back into the upper arm
    with ExactChecker(scene) as exact:
        problem = exact.collision(q)
    assert problem is not None and problem.startswith("held object 'rod' collides with panda_link"), problem
    robot = Robot(attached=scene.robot.attached)
    spheres = SphereChecker(scene, robot)
    assert bool((spheres.self_distance(torch.tensor(q, dtype=torch.float32)) < 0).any())


def test_costs_see_the_held_object():
    q = torch.tensor(READY).expand(1, 1, 50, 7)
    costs = {}
    for length in (0.6, 0.1):
        scene = scene_holding(length)
        robot = Robot(attached=scene.robot.attached)
        costs[length] = guide_costs(SphereChecker(scene, robot), PRESETS["1g"], q)["collision"].item()
    assert costs[0.6] > 0 and costs[0.1] == 0


def test_held_poses_match_the_pybullet_body():
    """Robot.held_poses (drawn by the app and the recording) puts the box where pybullet's checker has it."""
    rod = Box("rod", (0.02, -0.01, 0.15), (0.2, 0.1, 0.3, 0.927), (0.03, 0.04, 0.2))
    scene = Scene("tilted", (), READY, JointGoal(READY), RobotSetup(attached=(Attached("panda_link6", rod),)))
    robot = Robot(attached=scene.robot.attached, dtype=torch.float64)
    q = np.array([0.4, -0.3, 0.2, -2.0, 0.5, 1.8, -0.4])
    with ExactChecker(scene, robot) as exact:
        exact.collision(q)
        held, pb = exact.held_bodies[0].body, import_pybullet()
        position, quaternion = pb.getBasePositionAndOrientation(held, physicsClientId=exact.client)
        rotation = np.array(pb.getMatrixFromQuaternion(quaternion)).reshape(3, 3)
    pose = robot.held_poses(torch.tensor(q)).numpy()
    assert pose.shape == (1, 4, 4)
    assert np.allclose(pose[0, :3, 3], position, atol=1e-6)
    assert np.allclose(pose[0, :3, :3], rotation, atol=1e-6)
    assert robot.held_poses(torch.zeros(3, 5, 7)).shape == (3, 5, 1, 4, 4)
    assert Robot().held_poses(torch.zeros(2, 7)).shape == (2, 0, 4, 4)
