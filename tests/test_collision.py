import numpy as np
import pytest
import torch

from conftest import SCENES
from gpd_viz.collision import (
    MAX_STEP,
    ExactChecker,
    SphereChecker,
    check_path_reference,
    compare_with_exact,
    densify,
)
from gpd_viz.robot import FINE_SPHERES_FILE, READY, SPHERES_FILE, Robot
from gpd_viz.scene import Box, JointGoal, Scene, load_scene


def hand_position(q=READY):
    return Robot().link_pose(torch.tensor(q))[:3, 3].tolist()


def scene_with(*obstacles, opening=0.04):
    from gpd_viz.scene import RobotSetup

    return Scene("t", tuple(obstacles), READY, JointGoal(READY), RobotSetup(None, opening))


def test_densify_bounds_the_joint_step():
    path = np.array([READY, np.array(READY) + 0.5, np.array(READY) + [0.03, 0, 0, 0, 0, 0, 0]])
    samples, segment = densify(path)
    assert np.abs(np.diff(samples, axis=0)).max() <= MAX_STEP + 1e-12
    assert np.allclose(samples[0], path[0]) and np.allclose(samples[-1], path[-1])
    assert segment[0] == 0 and segment[-1] == 1 and set(segment) == {0, 1}
    assert densify(np.zeros((3, 6)))[0].shape == (3, 6)  # any number of joints
    with pytest.raises(ValueError, match="a path must have shape"):
        densify(np.zeros(6))


def test_a_path_or_configuration_of_another_arm_is_refused():
    with ExactChecker(scene_with()) as checker:
        with pytest.raises(ValueError, match=r"a path must have shape \(H, 7\), got \(3, 6\)"):
            checker.check_path(np.zeros((3, 6)))
        assert checker.config_problem(np.zeros(6)) == "expected 7 joint values, got shape (6,)"


def test_exact_checker_names_link_and_obstacle():
    block = Box("block", tuple(hand_position()), (0, 0, 0, 1), (0.1, 0.1, 0.1))
    with ExactChecker(scene_with(block)) as checker:
        reason = checker.config_problem(READY)
        assert reason is not None and "collides with obstacle 'block'" in reason and "mm deep" in reason
        assert checker.config_problem([0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0]) is None


def test_exact_checker_self_collision_and_limits():
    with ExactChecker(scene_with()) as checker:
        assert checker.config_problem(READY) is None
        folded = [0.0, 1.0, 0.0, -3.0, 0.0, 0.0, 0.0]  # forearm folded back onto the upper arm
        reason = checker.config_problem(folded)
        assert reason is not None and reason.startswith("self-collision")
        bad = list(READY)
        bad[3] = 0.2
        assert "joint limit: panda_joint4 = 0.2000 outside [-3.1416, 0.0000]" == checker.config_problem(bad)
        assert "not finite" in checker.config_problem([np.nan] * 7)


def test_check_path_reports_first_bad_waypoint():
    target = np.array(READY)
    target[0] = 1.5
    block_q = np.array(READY)
    block_q[0] = 1.0  # the hand passes through here on the way
    block = Box("wall", tuple(hand_position(block_q)), (0, 0, 0, 1), (0.05, 0.05, 0.05))
    path = np.linspace(READY, target, 6)
    with ExactChecker(scene_with(block)) as checker:
        verdict = checker.check_path(path)
        assert not verdict.valid and "'wall'" in verdict.reason
        first = verdict.config[0]
        assert 0.0 < first < 1.0 and verdict.waypoint == int(first // 0.3)  # waypoints every 0.3 rad
        assert checker.collision(verdict.config) is not None
        before = np.array(verdict.config)
        before[0] -= MAX_STEP
        assert checker.collision(before) is None  # it is the first bad sample
        ok = checker.check_path(path[:2])
        assert ok.valid and ok.checked == round(0.3 / MAX_STEP) + 1


def test_check_path_gives_the_verdict_of_a_sample_by_sample_check():
    """Paths through the dresser that collide, leave the joint limits (before, after or without a
    collision) or hold a nan: the batched limit check gives the same verdict, sample and count."""
    rng = np.random.default_rng(0)
    with ExactChecker(load_scene(SCENES / "dresser.json")) as checker:
        lower, upper = checker._lower, checker._upper
        paths = [np.linspace(rng.uniform(lower, upper), rng.uniform(lower, upper), 5) for _ in range(40)]
        paths += [np.linspace(READY, np.array(READY) + rng.normal(0, 1.5, 7), 6) for _ in range(40)]
        with_nan = np.linspace(READY, np.array(READY) + 0.5, 4)
        with_nan[2, 3] = np.nan
        paths.append(with_nan)
        verdicts = [checker.check_path(p) for p in paths]
        for path, v in zip(paths, verdicts):
            assert repr(v) == repr(check_path_reference(checker, path))  # repr: nan equals nan
        reasons = [v.reason or "" for v in verdicts]
        assert sum(r.startswith("joint limit") for r in reasons) >= 10 and "joint values are not finite" in reasons
        assert sum("collides" in r or "self-collision" in r for r in reasons) >= 10 and any(v.valid for v in verdicts)


def test_finger_opening_changes_the_verdict():
    """A box between the fingers fits with the hand open wide (0.065) but not at 0.01."""
    robot = Robot(finger_opening=0.065)
    tip = robot.link_pose(torch.tensor(READY), "panda_grasptarget")
    thin = Box("thin", tuple(tip[:3, 3].tolist()), (0, 0, 0, 1), (0.07, 0.07, 0.02))
    with ExactChecker(scene_with(thin, opening=0.065)) as wide:
        assert wide.config_problem(READY) is None
    with ExactChecker(scene_with(thin, opening=0.01)) as narrow:
        assert "finger collides with obstacle 'thin'" in narrow.config_problem(READY)


@pytest.mark.parametrize("name", ["dresser", "tabletop", "cubby"])
def test_sphere_checker_agrees_with_pybullet_and_errs_on_the_safe_side(name):
    scene = load_scene(SCENES / f"{name}.json")
    robot = Robot(finger_opening=scene.robot.finger_opening)
    g = torch.Generator().manual_seed(0)
    q = robot.lower + (robot.upper - robot.lower) * torch.rand(600, 7, generator=g)
    c = compare_with_exact(scene, robot, q)
    exact_obstacle, sphere_obstacle, exact_self, sphere_self = (
        c["exact_obstacle"],
        c["sphere_obstacle"],
        c["exact_self"],
        c["sphere_self"],
    )
    # Safe side: whatever pybullet finds in collision, the spheres find too.
    assert not (exact_obstacle & ~sphere_obstacle).any()
    assert not (exact_self & ~sphere_self & ~exact_obstacle).any()
    agreement = (exact_obstacle == sphere_obstacle).mean()
    assert exact_obstacle.sum() > 20 and agreement > 0.9, agreement


@pytest.mark.slow
@pytest.mark.parametrize("name", ["dresser", "tabletop", "cubby", "cubby_holding"])
def test_the_1cm_spheres_miss_nothing_and_agree_more(name):
    """3,000 random configurations per bundled scene: neither sphere model calls free what pybullet finds in
    collision, and the 1 cm model agrees with pybullet at least as often as the coarse one."""
    scene = load_scene(SCENES / f"{name}.json")
    agreement = {}
    for spheres in (SPHERES_FILE, FINE_SPHERES_FILE):
        robot = Robot(finger_opening=scene.robot.finger_opening, attached=scene.robot.attached, spheres=spheres)
        q = robot.lower + (robot.upper - robot.lower) * torch.rand(3000, 7, generator=torch.Generator().manual_seed(1))
        c = compare_with_exact(scene, robot, q)
        assert not (c["exact_obstacle"] & ~c["sphere_obstacle"]).any(), spheres.name
        assert not (c["exact_self"] & ~c["sphere_self"] & ~c["exact_obstacle"]).any(), spheres.name
        assert c["exact_obstacle"].sum() > 100
        agreement[spheres] = (c["exact_obstacle"] == c["sphere_obstacle"]).mean()
    assert agreement[FINE_SPHERES_FILE] >= agreement[SPHERES_FILE], agreement


def test_sphere_checker_gradients_push_out_of_collision():
    block = Box("block", tuple(hand_position()), (0, 0, 0, 1), (0.1, 0.1, 0.1))
    robot = Robot()
    checker = SphereChecker(scene_with(block), robot)
    q = torch.tensor([READY], requires_grad=True)
    depth = lambda x: (-checker.obstacle_distance(x)).clamp_min(0).sum()  # noqa: E731
    depth(q).backward()
    moved = (q - 0.05 * q.grad / q.grad.norm()).detach()
    assert depth(moved) < depth(q.detach())
    assert checker.in_collision(q).item() and not checker.valid(q).item()
