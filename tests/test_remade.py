"""Problems remade from their seeds: the committed sets, the new families, and training seeds apart from test seeds.

Two kinds of claim, kept apart:
- *remade*: the same seed gives the same problem on any x86-64 CPU that PyTorch supports, to
  :data:`JOINT_TOL` on joints and :data:`LENGTH_TOL` on obstacles. CI runs this module again under
  PyTorch's and MKL's lowest kernel capability, whose float rounding differs from the machine's own.
- *bitwise*: the same seed gives identical floats, which holds only within one machine and one kernel
  capability (``test_bitwise_the_same_within_one_process``).
"""

import dataclasses

import numpy as np
import pytest

from conftest import SCENES
from gpd_viz.data.generate import GenConfig, _usable_scene
from gpd_viz.data.scenegen import ALL_FAMILIES, FAMILIES, HARD_FAMILIES, family_scene, make_problem
from gpd_viz.data.testset import VALIDATION_SEED_BASE, problem_seed
from gpd_viz.data.wide_families import WIDE_FAMILIES
from gpd_viz.robot import Robot
from gpd_viz.scene import Scene, load_scene

pytestmark = pytest.mark.remade

JOINT_TOL = 1e-5  # rad
LENGTH_TOL = 1e-9  # m (and quaternion components): obstacles come from numpy's float64 draws alone


def assert_same_problem(new: Scene, ref: Scene) -> None:
    """``new`` is ``ref`` remade: the same obstacles, start and goal, to the tolerances above."""
    assert [(type(o), o.name) for o in new.obstacles] == [(type(o), o.name) for o in ref.obstacles], ref.name
    for a, b in zip(new.obstacles, ref.obstacles):
        numbers = [np.ravel(v) for v in dataclasses.astuple(a)[1:]], [np.ravel(v) for v in dataclasses.astuple(b)[1:]]
        np.testing.assert_allclose(np.concatenate(numbers[0]), np.concatenate(numbers[1]), rtol=0, atol=LENGTH_TOL)
    np.testing.assert_allclose(new.start, ref.start, rtol=0, atol=JOINT_TOL, err_msg=f"{ref.name} start")
    np.testing.assert_allclose(new.goal.joints, ref.goal.joints, rtol=0, atol=JOINT_TOL, err_msg=f"{ref.name} goal")


@pytest.mark.parametrize("family", FAMILIES)
def test_plain_problems_are_remade_from_their_seeds(family):
    """Held-out problems; the hard variants' extra draws leave the plain families as they were."""
    for k in range(2):
        ref = load_scene(SCENES / "heldout" / family / f"{family}_{k:04d}.json")
        assert ref.meta["seed"] == problem_seed(family, k, ref.meta.get("attempt", 0))
        assert_same_problem(make_problem(family, ref.meta["seed"], name=ref.name), ref)


@pytest.mark.parametrize("family", HARD_FAMILIES)
def test_hard_sample_is_proven_solvable_and_remade_from_its_seed(family):
    paths = sorted((SCENES / "hard" / family).glob("*.json"))
    assert paths, f"no committed sample of {family}"
    for path in paths:
        scene = load_scene(path)
        meta = scene.meta
        assert meta["family"] == family and meta["solvable"] is True and meta["solvable_by"] == "rrt-connect 30 s"
        k = int(path.stem.rsplit("_", 1)[1])
        assert meta["seed"] == problem_seed(family, k, meta.get("attempt", 0))
        assert_same_problem(make_problem(family, meta["seed"], name=scene.name), scene)


@pytest.mark.parametrize("family", ALL_FAMILIES)
def test_validation_problems_are_remade_from_their_seeds(family):
    """The validation set (tuning and model choice) comes from seeds of its own."""
    ref = load_scene(SCENES / "validation" / family / f"{family}_0000.json")
    seed = problem_seed(family, 0, ref.meta.get("attempt", 0), VALIDATION_SEED_BASE)
    assert ref.meta["seed"] == seed and ref.meta["seed_base"] == VALIDATION_SEED_BASE
    assert_same_problem(make_problem(family, seed, name=ref.name), ref)


def test_bitwise_the_same_within_one_process():
    """Bitwise equality is a claim about one machine and one kernel capability only."""
    first, again = (make_problem("cubby_hard", 7) for _ in range(2))
    assert (first.obstacles, first.start, first.goal) == (again.obstacles, again.start, again.goal)


def test_a_problem_differs_from_a_close_one():
    """The comparison can fail: a joint off by twice the tolerance, or an obstacle moved, is caught."""
    ref = load_scene(SCENES / "heldout" / "cubby" / "cubby_0000.json")
    start = (ref.start[0] + 2 * JOINT_TOL, *ref.start[1:])
    with pytest.raises(AssertionError, match="start"):
        assert_same_problem(dataclasses.replace(ref, start=start), ref)
    first = ref.obstacles[0]
    moved = dataclasses.replace(first, position=(first.position[0] + 1e-6, *first.position[1:]))
    with pytest.raises(AssertionError):
        assert_same_problem(dataclasses.replace(ref, obstacles=(moved, *ref.obstacles[1:])), ref)


@pytest.mark.parametrize("family", WIDE_FAMILIES)
def test_wide_family_problems_are_valid(family):
    """Bookshelves, boxes and cluttered tables give collision-free starts and goals within limits."""
    from gpd_viz.collision import ExactChecker

    for seed in range(2):
        scene = make_problem(family, 20_000_000 + seed)
        assert scene.obstacles and scene.start != scene.goal.joints
        with ExactChecker(scene) as checker:
            assert checker.config_problem(scene.start) is None and checker.config_problem(scene.goal.joints) is None


def _obstacle_key(obstacles) -> tuple:
    """Obstacles rounded to 0.1 mm: two scenes this close are the same scene."""
    return tuple(
        (type(o).__name__, *np.round(np.concatenate([np.ravel(v) for v in dataclasses.astuple(o)[1:]]), 4))
        for o in obstacles
    )


def test_no_training_scene_equals_a_test_scene():
    """Training scenes come from seed sequences (seed, index), test problems from plain integers: the first
    scenes of a data set of every family share no obstacle layout with any committed test or validation problem."""
    tests = {
        _obstacle_key(load_scene(path).obstacles)
        for folder in ("heldout", "hard_sets", "hard", "validation")
        for path in (SCENES / folder).rglob("*.json")
    }
    assert len(tests) > 1800
    config = GenConfig(families=ALL_FAMILIES, scenes=20 * len(ALL_FAMILIES))
    for index in range(config.scenes):  # first draws: most scenes of a data set
        family = config.families[index % len(config.families)]
        obstacles, _ = family_scene(family, np.random.default_rng([config.seed, index]))
        assert _obstacle_key(obstacles) not in tests, f"training scene {index} ({family}) is a test scene"
    robot = Robot()
    for index in range(len(ALL_FAMILIES)):  # the draws datagen keeps, after any redraws
        family = config.families[index]
        found = _usable_scene(config, family, family, np.random.default_rng([config.seed, index]), robot)
        if found is not None:
            found[1].close()
            assert _obstacle_key(found[0].obstacles) not in tests, f"training scene {index} ({family}) is a test scene"
    # and the check can fail: a test problem's own first scene is found
    ref = load_scene(SCENES / "heldout" / "dresser" / "dresser_0000.json")
    remade = make_problem("dresser", ref.meta["seed"])
    assert _obstacle_key(remade.obstacles) in tests
