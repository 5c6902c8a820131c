"""The scene families carried over to another arm's workspace, from its kinematics (gpd_viz.data.workspace)."""

import numpy as np
import pytest
import torch

from gpd_viz.data.placing import quat
from gpd_viz.data.scenegen import ALL_FAMILIES, family_scene
from gpd_viz.data.workspace import carry_over, panda_workspace, setup_workspace
from gpd_viz.ik import IKOptions, solve_batch
from gpd_viz.robot import Robot
from gpd_viz.robot_card import load_card
from gpd_viz.scene import Box, Cylinder, RobotSetup, load_scene
from utils import xarm6_scene


@pytest.fixture(scope="module")
def xarm6(tmp_path_factory) -> RobotSetup:
    return load_scene(xarm6_scene(tmp_path_factory.mktemp("xarm6"))).robot


def test_the_workspace_comes_from_the_kinematics(xarm6):
    panda, iiwa, xarm = panda_workspace(), setup_workspace(load_card("robots/iiwa").setup()), setup_workspace(xarm6)
    # The shoulder is the second joint's origin (the first whose axis crosses the base joint's): in the URDFs,
    # the Panda's joint2 at 0.333 m, the iiwa's joint2 at 0.1575 + 0.2025 m, the xArm6's joint2 at 0.267 m.
    assert np.allclose([panda.shoulder, iiwa.shoulder, xarm.shoulder], [[0, 0, 0.333], [0, 0, 0.36], [0, 0, 0.267]])
    assert panda.grasp_depth == 0.105
    assert iiwa.grasp_depth == pytest.approx(0.0607, abs=1e-3)  # its flange spheres along link 7's z
    assert xarm.grasp_depth == pytest.approx(0.05)  # the one sphere of radius 5 cm at link6's origin
    assert 0.9 < panda.reach < 1.0 and xarm.reach < 0.85 * panda.reach
    # The reach is the 99th percentile: about 1 % of random poses reach further.
    robot = Robot.of(RobotSetup(), dtype=torch.float64)
    q = robot.lower + (robot.upper - robot.lower) * torch.rand(4000, 7, generator=torch.Generator().manual_seed(5))
    pose = robot.link_pose(q.double())
    grasp = pose[:, :3, 3] + panda.grasp_depth * pose[:, :3, 2]
    beyond = float(((grasp - torch.tensor(panda.shoulder)).norm(dim=-1) > panda.reach).double().mean())
    assert 0.003 < beyond < 0.025


def test_the_panda_draws_its_scenes_as_before():
    setup = Robot.of(RobotSetup(None, 0.04)).setup  # what datagen passes: a URDF path, another opening
    assert setup_workspace(setup) == panda_workspace()
    for family in ALL_FAMILIES:
        obstacles, targets = family_scene(family, np.random.default_rng(3))
        same_obstacles, same_targets = family_scene(family, np.random.default_rng(3), panda_workspace())
        assert same_obstacles == obstacles and len(same_targets) == len(targets)
        assert all(np.array_equal(a.position, b.position) for a, b in zip(targets, same_targets))


def test_a_carried_over_scene_is_the_same_scene_scaled_about_the_shoulder(xarm6):
    source, to = panda_workspace(), setup_workspace(xarm6)
    k = to.reach / source.reach
    obstacles, targets = family_scene("cubby", np.random.default_rng(0))
    moved, aimed = carry_over(obstacles, targets, to)
    for a, b in zip(obstacles, moved):
        assert type(a) is type(b) and a.name == b.name and a.quaternion_xyzw == b.quaternion_xyzw
        expected = np.array(to.shoulder) + k * (np.array(a.position) - np.array(source.shoulder))
        assert np.allclose(b.position, expected)
        if isinstance(a, Box):
            assert np.allclose(b.size, k * np.array(a.size))
        if isinstance(a, Cylinder):
            assert (b.radius, b.height) == pytest.approx((k * a.radius, k * a.height))
    for a, b in zip(targets, aimed):
        assert np.array_equal(a.rotation, b.rotation) and a.region == b.region
        grasp_a = a.position + source.grasp_depth * a.rotation[:, 2]
        grasp_b = b.position + to.grasp_depth * b.rotation[:, 2]
        assert np.allclose(grasp_b, np.array(to.shoulder) + k * (grasp_a - np.array(source.shoulder)))
    same = carry_over(obstacles, targets, source)
    assert same[0] is obstacles and same[1] is targets  # nothing mapped


def reachable(setup: RobotSetup, targets) -> float:
    """The fraction of hand targets that IK reaches (collisions aside)."""
    robot = Robot.of(setup, dtype=torch.float64)
    positions = torch.tensor(np.array([t.position for t in targets]))
    quats = torch.tensor([quat(t.rotation) for t in targets])
    seeds = torch.tensor(robot.ready, dtype=torch.float64).expand(len(targets), 1, robot.dof)
    generator = torch.Generator().manual_seed(0)
    _, done = solve_batch(robot, positions, quats, seeds=seeds, generator=generator, options=IKOptions(num_seeds=12))
    return float(done.any(-1).double().mean())


@pytest.mark.parametrize("family", ["tabletop", "dresser"])
def test_a_shorter_arm_reaches_the_carried_over_targets(xarm6, family):
    drawn = [family_scene(family, np.random.default_rng(seed)) for seed in range(4)]
    as_drawn = [t for _, targets in drawn for t in targets]
    carried = [t for scene in drawn for t in carry_over(*scene, setup_workspace(xarm6))[1]]
    before, after = reachable(xarm6, as_drawn), reachable(xarm6, carried)
    assert after > 0.95 and after > before + 0.1, (before, after)
