import math

import pytest
import torch

from conftest import benchmarks_or_skip
from gpd_viz.cli import main
from gpd_viz.importers import load_moveit, load_problems, load_robometrics
from gpd_viz.robot import Robot
from gpd_viz.scene import Box, Cylinder, JointGoal, PoseGoal, SceneError

SCENE = """
world:
  collision_objects:
    - id: shelf
      pose: {position: [1.0, 0.0, 0.0], orientation: [0, 0, 0.7071067811865476, 0.7071067811865476]}
      primitives:
        - {type: box, dimensions: [0.1, 0.2, 0.3]}
        - {type: cylinder, dimensions: [0.4, 0.05]}
      primitive_poses:
        - {position: [0.5, 0, 0], orientation: [0, 0, 0, 1]}
        - {position: [0, 0, 0.2], orientation: [0, 0, 0, 1]}
"""
REQUEST = """
start_state:
  joint_state:
    name: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6, panda_joint7,
           panda_finger_joint1, panda_finger_joint2]
    position: [0, -0.785, 0, -2.356, 0, 1.571, 0.785, 0.065, 0.065]
goal_constraints:
  - joint_constraints:
      - {joint_name: panda_joint7, position: 0.7}
      - {joint_name: panda_joint1, position: 0.1}
      - {joint_name: panda_joint2, position: 0.2}
      - {joint_name: panda_joint3, position: 0.3}
      - {joint_name: panda_joint4, position: -1.4}
      - {joint_name: panda_joint5, position: 0.5}
      - {joint_name: panda_joint6, position: 1.6}
"""


def write_pair(tmp_path, scene=SCENE, request=REQUEST):
    (tmp_path / "scene0001.yaml").write_text(scene)
    (tmp_path / "request0001.yaml").write_text(request)
    return tmp_path / "scene0001.yaml", tmp_path / "request0001.yaml"


def test_moveit_pair_object_pose_dimensions_and_joint_order(tmp_path):
    scene = load_moveit(*write_pair(tmp_path))
    box, cylinder = scene.obstacles
    assert isinstance(box, Box) and box.size == (0.1, 0.2, 0.3)
    # the object's pose (yaw 90 deg at x = 1) carries its primitives: local +x 0.5 lands at y = +0.5
    assert box.position == pytest.approx((1.0, 0.5, 0.0), abs=1e-9)
    assert box.quaternion_xyzw == pytest.approx((0, 0, math.sqrt(0.5), math.sqrt(0.5)))
    assert isinstance(cylinder, Cylinder) and (cylinder.height, cylinder.radius) == (0.4, 0.05)
    assert cylinder.position == pytest.approx((1.0, 0.0, 0.2))
    assert scene.goal == JointGoal((0.1, 0.2, 0.3, -1.4, 0.5, 1.6, 0.7))  # reordered by joint name
    assert scene.robot.finger_opening == 0.065


@pytest.mark.parametrize(
    "scene, request_text, words",
    [
        (SCENE.replace("type: box", "type: cone"), REQUEST, "unsupported primitive type 'cone'"),
        (SCENE.replace("[0.1, 0.2, 0.3]", "[0.1, 0.2]"), REQUEST, "dimensions: must have 3 numbers"),
        (SCENE.replace("[0.1, 0.2, 0.3]", "[0.1, -0.2, 0.3]"), REQUEST, "dimensions[1]: must be positive"),
        (
            SCENE,
            REQUEST.replace("panda_joint7, position: 0.7", "panda_joint9, position: 0.7"),
            "missing arm joint(s): panda_joint7",
        ),
        (SCENE, REQUEST.replace("0.785, 0.065", "0.785, .nan"), "must be finite"),
        (SCENE + "\n  - [unclosed", REQUEST, "invalid YAML"),
        (
            "world:\n  collision_objects:\n    - {id: a, primitives: 5, primitive_poses: 5}\n",
            REQUEST,
            "scene0001.yaml: world.collision_objects[0].primitives: must be a list, got number 5",
        ),
        (
            SCENE,
            "start_state:\n  joint_state: 5\ngoal_constraints: []\n",
            "request0001.yaml: start_state.joint_state: must be an object with 'name' and 'position', got number 5",
        ),
        (
            SCENE,
            REQUEST.split("  - joint_constraints:")[0] + "  - joint_constraints: 7\n",
            "request0001.yaml: goal_constraints[0].joint_constraints: must be a list, got number 7",
        ),
    ],
)
def test_moveit_bad_input(tmp_path, scene, request_text, words):
    with pytest.raises(SceneError) as info:
        load_moveit(*write_pair(tmp_path, scene, request_text))
    assert words in str(info.value) and str(tmp_path) in str(info.value)


def test_folder_collects_errors_and_goes_on(tmp_path):
    write_pair(tmp_path)
    (tmp_path / "request0002.yaml").write_text(REQUEST)  # its scene0002.yaml is missing
    errors = []
    problems = load_problems(tmp_path, errors)
    assert [p.name for p in problems] == ["0001"]
    assert len(errors) == 1 and "no matching PlanningScene file scene0002.yaml" in str(errors[0])
    with pytest.raises(SceneError):
        load_problems(tmp_path)


ROBOMETRICS = """myset:
  - start: [0, -0.785, 0, -2.356, 0, 1.571, 0.785]
    goal_pose: {position_xyz: [0.5, 0, 0.4], quaternion_wxyz: [0, 1, 0, 0]}
"""


@pytest.mark.parametrize(
    "line, words",
    [
        ("obstacles: [1, 2]", "myset[0].obstacles: must be a mapping of obstacle kinds, got a list of 2"),
        ("goal_ik: 5", "myset[0].goal_ik: must be a list of joint vectors, got number 5"),
    ],
)
def test_robometrics_fields_of_the_wrong_type_are_named(tmp_path, capsys, line, words):
    path = tmp_path / "problems.yaml"
    path.write_text(ROBOMETRICS + f"    {line}\n")
    assert main(["check", "-q", str(path)]) == 1
    out, err = capsys.readouterr()
    assert f"error: {path}: {words}" in err and out.strip().splitlines()[-1] == "valid: 0/1"


def test_motionbenchmaker_sets_load_as_they_are():
    problems = load_problems(benchmarks_or_skip() / "motionbenchmaker")
    sets = {p.set for p in problems}
    assert sets == {"bookshelf_small_panda", "box_panda", "table_pick_panda"} and len(problems) == 300
    assert all(p.scene.robot.finger_opening == 0.065 for p in problems)
    assert all(isinstance(p.scene.goal, JointGoal) for p in problems)
    kinds = {type(o) for p in problems for o in p.scene.obstacles}
    assert kinds == {Box, Cylinder}


def test_robometrics_pose_goals_match_their_ik_solutions():
    """The file's goal_ik solutions reach its goal_pose under our FK: frames and quaternion order agree."""
    problems = load_robometrics(benchmarks_or_skip() / "robometrics" / "demo_set.yaml")
    assert len(problems) == 5 and problems[0].set == "demo_set/bookshelf_small_panda"
    robot = Robot()
    for p in problems:
        goal = p.scene.goal
        assert isinstance(goal, PoseGoal) and goal.link == "panda_hand" and len(goal.candidates) > 0
        pose = robot.link_pose(torch.tensor(goal.candidates), goal.link)
        error = (pose[:, :3, 3] - torch.tensor(goal.position)).norm(dim=-1)
        assert error[0] < 1e-3 and error.max() < 0.015  # the file's later solutions are approximate
        target = robot_rotation(goal.quaternion_xyzw)
        cos = ((pose[:, :3, :3] * target).sum((-1, -2)) - 1) / 2  # cos of the angle between them
        assert cos[0] > math.cos(math.radians(0.5)) and cos.min() > math.cos(math.radians(7))


def robot_rotation(q):
    from gpd_viz.geometry import quaternion_xyzw_to_matrix

    return quaternion_xyzw_to_matrix(torch.tensor(q, dtype=torch.float32))
