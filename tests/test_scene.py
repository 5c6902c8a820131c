import copy
import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import SCENES
from gpd_viz.scene import (
    Box,
    Cylinder,
    JointGoal,
    PoseGoal,
    SceneError,
    Sphere,
    load_scene,
    save_scene,
    scene_from_dict,
    scene_to_dict,
)
from utils import VALID


def error_of(data, tmp_path=None) -> SceneError:
    with pytest.raises(SceneError) as info:
        scene_from_dict(data, source="x.json")
    return info.value


def test_bundled_scenes_load():
    for name in ("dresser", "tabletop", "cubby"):
        scene = load_scene(SCENES / f"{name}.json")
        assert scene.name == name and len(scene.obstacles) >= 5
        assert len(scene.start) == 7


def test_attached_objects_round_trip(tmp_path):
    held = {
        "type": "box",
        "name": "cup",
        "link": "panda_hand",
        "position": [0, 0, 0.12],
        "quaternion_xyzw": [0, 0, 0, 1],
        "size": [0.05, 0.05, 0.08],
    }
    scene = scene_from_dict({**VALID, "robot": {"attached": [held]}}, source="demo.json")
    (a,) = scene.robot.attached
    assert a.link == "panda_hand" and a.box == Box("cup", (0, 0, 0.12), (0, 0, 0, 1), (0.05, 0.05, 0.08))
    save_scene(scene, tmp_path / "s.json")
    assert load_scene(tmp_path / "s.json").robot == scene.robot


def test_round_trip(tmp_path):
    scene = scene_from_dict(VALID, source="demo.json")
    assert isinstance(scene.obstacles[0], Box) and scene.obstacles[0].size == (0.8, 1.2, 0.02)
    assert isinstance(scene.obstacles[1], Cylinder) and scene.obstacles[1].height == 0.2
    assert isinstance(scene.obstacles[2], Sphere)
    assert isinstance(scene.goal, JointGoal)
    save_scene(scene, tmp_path / "s.json")
    again = load_scene(tmp_path / "s.json")
    assert again.obstacles == scene.obstacles and again.start == scene.start and again.goal == scene.goal


def test_pose_goal_and_quaternion_normalised():
    data = copy.deepcopy(VALID)
    data["goal"] = {"position": [0.5, 0, 0.4], "quaternion_xyzw": [0, 2, 0, 0], "candidates": [VALID["start"]]}
    scene = scene_from_dict(data)
    assert isinstance(scene.goal, PoseGoal)
    assert scene.goal.quaternion_xyzw == (0, 1, 0, 0) and scene.goal.link is None  # the robot's tool link
    assert len(scene.goal.candidates) == 1
    assert scene_from_dict(scene_to_dict(scene)).goal == scene.goal


@pytest.mark.parametrize(
    "mutate, field, words",
    [
        (lambda d: d.pop("start"), "start", "missing"),
        (lambda d: d["obstacles"][0].pop("size"), "obstacles[0].size", "missing"),
        (lambda d: d["obstacles"][0].update(size=[1, 2]), "obstacles[0].size", "3 numbers, got 2"),
        (lambda d: d["obstacles"][0].update(size=[1, -2, 1]), "obstacles[0].size[1]", "positive"),
        (lambda d: d["obstacles"][1].update(radius=0), "obstacles[1].radius", "positive"),
        (lambda d: d["obstacles"][2].update(type="cone"), "obstacles[2].type", "unknown obstacle type 'cone'"),
        (lambda d: d["obstacles"][0].update(type=[]), "obstacles[0].type", "unknown obstacle type []"),
        (lambda d: d["obstacles"][0].update(position=[0, float("nan"), 0]), "obstacles[0].position[1]", "finite"),
        (lambda d: d["obstacles"][0].update(position=[0, "a", 0]), "obstacles[0].position[1]", "number"),
        (lambda d: d["obstacles"][0].update(quaternion_xyzw=[0, 0, 0, 0]), "obstacles[0].quaternion_xyzw", "zero"),
        (lambda d: d["obstacles"][0].update(colour="red"), "obstacles[0]", "colour"),
        (lambda d: d.update(start=[0] * 6), "start", "7 numbers, got 6"),
        (lambda d: d.update(start=[0] * 6 + [math.inf]), "start[6]", "finite"),
        (lambda d: d.update(start=[10**400] + [0] * 6), "start[0]", "an integer too large for a float"),
        (lambda d: d["obstacles"][0].update(size=[1e200, 1, 1]), "obstacles[0].size[0]", "at most 10000 in size"),
        (  # its squares would overflow, and the quaternion would come out zero: a box that rotates nothing
            lambda d: d["obstacles"][0].update(quaternion_xyzw=[1e308, 1e308, 0, 0]),
            "obstacles[0].quaternion_xyzw[0]",
            "at most 10000 in size",
        ),
        (lambda d: d.update(goal={"joints": [0] * 8}), "goal.joints", "7 numbers, got 8"),
        (lambda d: d.update(goal={"pose": 1}), "goal", "joints"),
        (lambda d: d.update(goal={"position": [0, 0, 0]}), "goal.quaternion_xyzw", "missing"),
        (lambda d: d.update(robot={"finger_opening": 0.5}), "robot.finger_opening", "[0, 0.1]"),
        (lambda d: d.update(robot={"attached": {"type": "box"}}), "robot.attached", "must be a list"),
        (
            lambda d: d.update(robot={"attached": [{"type": "sphere", "position": [0, 0, 0], "radius": 0.1}]}),
            "robot.attached[0].type",
            "must be boxes",
        ),
        (
            lambda d: d.update(
                robot={
                    "attached": [
                        {"type": "box", "position": [0, 0, 0], "quaternion_xyzw": [0, 0, 0, 1], "size": [0.1, 0, 0.1]}
                    ]
                }
            ),
            "robot.attached[0].size[1]",
            "positive",
        ),
        (lambda d: d.update(obstacles={}), "obstacles", "must be a list"),
        (lambda d: d["obstacles"][1].update(name="table"), "obstacles", "unique"),
        (lambda d: d.update(extra=1), "", "extra"),
        (lambda d: d.update(format="other/9"), "format", "unsupported"),
    ],
)
def test_bad_fields_name_file_field_and_problem(mutate, field, words):
    data = copy.deepcopy(VALID)
    mutate(data)
    e = error_of(data)
    assert e.source == "x.json" and e.field == field and words in e.problem, str(e)
    assert str(e).startswith("x.json")


def test_bad_files(tmp_path):
    cases = {
        "missing.json": None,
        "bad.json": b'{"name": ',
        "latin1.json": '{"name": "caf\xe9"}'.encode("latin-1"),
        "list.json": b"[1, 2]",
        "deep.json": b"[" * 100_000,
        "digits.json": b'{"start": [1' + b"0" * 5000 + b"]}",
        "twice.json": b'{"start": [0, 0, 0, 0, 0, 0, 0], "goal": {"joints": [0, 0, 0, 0, 0, 0, 0]}, "start": []}',
    }
    messages = {}
    for name, content in cases.items():
        if content is not None:
            (tmp_path / name).write_bytes(content)
        with pytest.raises(SceneError) as info:
            load_scene(tmp_path / name)
        messages[name] = str(info.value)
        assert str(tmp_path / name) in messages[name]
    assert "not found" in messages["missing.json"]
    assert "invalid JSON at line 1" in messages["bad.json"]
    assert "not UTF-8" in messages["latin1.json"]
    assert "top level must be an object" in messages["list.json"]
    assert "invalid JSON: nested too deeply" in messages["deep.json"]
    assert "invalid JSON: a number with thousands of digits" in messages["digits.json"]
    assert "invalid JSON: the key 'start' is given twice in one object" in messages["twice.json"]
    with pytest.raises(SceneError, match="is a directory"):
        load_scene(tmp_path)


json_values = st.recursive(
    st.none() | st.booleans() | st.floats(allow_nan=True) | st.integers() | st.text(max_size=5),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=12,
)


@settings(max_examples=300, suppress_health_check=[HealthCheck.too_slow], deadline=None)
@given(
    path=st.lists(
        st.sampled_from(
            [
                "obstacles",
                0,
                1,
                2,
                "size",
                "position",
                "goal",
                "joints",
                "start",
                "robot",
                "radius",
                "type",
                "quaternion_xyzw",
            ]
        ),
        min_size=1,
        max_size=3,
    ),
    value=json_values,
)
def test_parser_never_crashes_on_mutations(path, value):
    """Any value planted anywhere gives a Scene or a SceneError, never another exception."""
    data = copy.deepcopy(VALID)
    node = data
    for key in path[:-1]:
        try:
            node = node[key]
        except (KeyError, IndexError, TypeError):
            return
    try:
        node[path[-1]] = value
    except (TypeError, IndexError):
        return
    try:
        scene_from_dict(json.loads(json.dumps(data)), source="m.json")
    except SceneError as e:
        assert str(e).startswith("m.json")
