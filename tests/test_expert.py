import numpy as np

from conftest import SCENES
from gpd_viz.collision import ExactChecker, SphereChecker
from gpd_viz.data.expert import expert_trajectory
from gpd_viz.robot import Robot
from gpd_viz.scene import load_scene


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
