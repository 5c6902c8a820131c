"""The exact verdict on a batch of paths: the same as the exact checker's path by path."""

import numpy as np
import pytest

from conftest import SCENES
from gpd_viz.collision import ExactChecker
from gpd_viz.robot import READY
from gpd_viz.scene import load_scene, scene_from_dict
from gpd_viz.validity import paths_pass


def swing(yaw_from: float, yaw_to: float) -> np.ndarray:
    """READY with the base turned from one yaw to the other: (2, 7), the hand sweeping an arc in front."""
    path = np.array([READY, READY])
    path[:, 0] = yaw_from, yaw_to
    return path


def test_paths_pass_matches_check_path_and_checks_between_waypoints():
    # A block where READY's hand is: the swing from -1 to +1 rad passes through it, while both its
    # waypoints are 0.3 m clear of it.
    block = {
        "type": "box",
        "name": "block",
        "position": [0.31, 0.0, 0.49],
        "quaternion_xyzw": [0, 0, 0, 1],
        "size": [0.08, 0.08, 0.08],
    }
    scene = scene_from_dict({"obstacles": [block], "start": list(READY), "goal": {"joints": list(READY)}})
    through = swing(-1.0, 1.0)
    beside = swing(-1.0, -0.6)
    out_of_limits = swing(-1.0, -0.6)
    out_of_limits[1, 3] = 0.1  # panda_joint4's upper limit is -0.07
    paths = np.stack([through, beside, out_of_limits])
    with ExactChecker(scene) as checker:
        assert [checker.config_problem(q) for q in through] == [None, None]
        passed = paths_pass(checker, paths)
        expected = [checker.check_path(p).valid for p in paths]
    assert passed.tolist() == expected == [False, True, False]


def test_paths_pass_matches_check_path_on_random_paths_of_a_real_scene():
    rng = np.random.default_rng(0)
    with ExactChecker(load_scene(SCENES / "dresser.json")) as checker:
        lower, upper = checker.robot.lower.double().numpy(), checker.robot.upper.double().numpy()
        paths = [np.linspace(READY, np.array(READY) + rng.normal(0, s, 7), 6) for s in [0.3] * 40 + [1.5] * 40]
        paths += [np.linspace(rng.uniform(lower, upper), rng.uniform(lower, upper), 6) for _ in range(20)]
        expected = [checker.check_path(p).valid for p in paths]
        assert paths_pass(checker, np.stack(paths)).tolist() == expected
    assert 10 <= sum(expected) <= 90  # both verdicts are well represented


def test_paths_pass_wants_a_batch_of_paths():
    scene = scene_from_dict({"start": list(READY), "goal": {"joints": list(READY)}})
    with ExactChecker(scene) as checker, pytest.raises(ValueError, match=r"\(M, H, 7\), got \(2, 7\)"):
        paths_pass(checker, swing(0.0, 0.1))
