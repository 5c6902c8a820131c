import numpy as np
import torch

from conftest import SCENES
from gpd_viz import bernstein
from gpd_viz.collision import ExactChecker, SphereChecker
from gpd_viz.data.expert import expert_trajectory, repair, resample
from gpd_viz.robot import Robot
from gpd_viz.scene import load_scene


def test_resample_is_even_by_arc_length_and_keeps_ends():
    path = np.array([[0.0] * 7, [1.0] + [0.0] * 6, [1.0, 3.0] + [0.0] * 5])
    q = resample(path, 9)
    assert q.shape == (9, 7) and np.allclose(q[0], path[0]) and np.allclose(q[-1], path[-1])
    steps = np.linalg.norm(np.diff(q, axis=0), axis=1)
    assert np.allclose(steps, 0.5)


def test_expert_polynomials_pass_the_exact_checker():
    scene = load_scene(SCENES / "cubby.json")
    robot = Robot()
    with ExactChecker(scene, robot) as checker:
        spheres = SphereChecker(scene, robot)
        accepted = 0
        for seed in range(3):
            e = expert_trajectory(checker, spheres, scene.start, scene.goal.joints, seed=seed)
            if e.rejection is None:
                accepted += 1
                assert e.alpha.shape == (7, 8) and e.waypoints.shape == (50, 7)
                assert np.allclose(e.alpha[:, 0], scene.start) and np.allclose(e.alpha[:, -1], scene.goal.joints)
                assert checker.check_path(e.waypoints).valid
        assert accepted >= 2


def test_repair_reduces_penetration_and_keeps_the_ends():
    scene = load_scene(SCENES / "dresser.json")
    robot = Robot()
    spheres = SphereChecker(scene, robot)
    start, goal = torch.tensor(scene.start), torch.tensor(scene.goal.joints)
    straight = torch.stack([start + (goal - start) * t for t in torch.linspace(0, 1, 50)]).T  # (7, 50)
    alpha = bernstein.fit(straight)
    depth = lambda a: (-spheres.obstacle_distance((a @ bernstein.basis()).T)).clamp_min(0).sum()  # noqa: E731
    assert depth(alpha) > 0  # the straight line through the dresser collides
    fixed = repair(alpha, spheres, steps=60)
    assert depth(fixed) < 0.5 * depth(alpha)
    assert torch.equal(fixed[:, 0], alpha[:, 0]) and torch.equal(fixed[:, -1], alpha[:, -1])
