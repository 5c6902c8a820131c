"""Planning problems: obstacles, robot set-up, start and goal, and their JSON format.

A scene is one planning problem in the robot base frame (metres, radians,
quaternions in x y z w order). The JSON format is documented in
``docs/scene_format.md``; :func:`load_scene` and :func:`scene_from_dict` check every
field and raise :class:`SceneError` naming the file, the field and the problem.

This module knows only the format; whether joints are within the robot's limits
or the start collides is judged by :mod:`gpd_viz.validity`, which has the robot.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

FORMAT = "gpd_viz.scene/1"
ARM_DOF = 7
DEFAULT_FINGER_OPENING = 0.04  # per finger joint: the URDF's upper limit, hand fully open
# Scenes are in metres and radians: a larger value is a slip of units or an overflow, and pybullet's
# geometry loses its precision long before 1e100 (a box of that size collides with nothing).
MAX_MAGNITUDE = 1e4
MAX_FINGER_OPENING = 0.1  # per finger joint: the most a scene may ask for (from 0)
FINGER_JOINTS = ("panda_finger_joint1", "panda_finger_joint2")  # held at the finger opening

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
Joints = tuple[float, ...]


class SceneError(ValueError):
    """A problem with a scene file: which file, which field, what is wrong."""

    def __init__(self, source: str, field: str, problem: str):
        self.source, self.field, self.problem = source, field, problem
        where = f"{source}: {field}" if field else source
        super().__init__(f"{where}: {problem}")


@dataclass(frozen=True)
class Box:
    name: str
    position: Vec3
    quaternion_xyzw: Quat
    size: Vec3  # full edge lengths along the local x, y, z axes


@dataclass(frozen=True)
class Cylinder:
    name: str
    position: Vec3  # centre of the cylinder
    quaternion_xyzw: Quat  # local z is the axis
    radius: float
    height: float  # full height


@dataclass(frozen=True)
class Sphere:
    name: str
    position: Vec3
    radius: float
    quaternion_xyzw: Quat = (0.0, 0.0, 0.0, 1.0)  # kept only so every obstacle has a pose


Obstacle = Box | Cylinder | Sphere


@dataclass(frozen=True)
class Attached:
    """A box held by the robot: rigidly fixed to ``link`` (None: the tool link), its pose in that link's frame."""

    link: str | None
    box: Box


@dataclass(frozen=True)
class RobotSetup:
    urdf: str | None = None  # None: franka_panda/panda.urdf from pybullet_data
    finger_opening: float = DEFAULT_FINGER_OPENING  # per finger joint, metres
    attached: tuple[Attached, ...] = ()  # objects in the hand: part of the robot for costs and verdicts
    spheres: str | None = None  # the collision-sphere file; None: the Panda's shipped one
    tool_link: str | None = None  # None: the URDF's, the link the last joint carries (the Panda's hand)
    card: str | None = None  # the prepared robot folder that gave urdf, spheres, tool_link and ready, if one did
    ready: Joints | None = None  # the card's neutral pose; None: the Panda's READY, else mid-limits


@dataclass(frozen=True)
class JointGoal:
    joints: Joints


@dataclass(frozen=True)
class PoseGoal:
    position: Vec3
    quaternion_xyzw: Quat
    link: str | None = None  # None: the robot's tool link
    candidates: tuple[Joints, ...] = ()  # IK solutions offered by the problem, tried first


Goal = JointGoal | PoseGoal


@dataclass(frozen=True)
class Scene:
    name: str
    obstacles: tuple[Obstacle, ...]
    start: Joints
    goal: Goal
    robot: RobotSetup = field(default_factory=RobotSetup)
    source: str = "<memory>"  # where the scene was read from, for messages
    meta: dict = field(default_factory=dict, compare=False)  # free-form notes, e.g. family, seed, solvable


# ----------------------------------------------------------------------------- parsing


class _Reader:
    """Typed access to a JSON-like tree that reports errors with their field path."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, problem: str) -> SceneError:
        return SceneError(self.source, path, problem)

    def get(self, obj: dict, key: str, path: str, required: bool = True, default: Any = None) -> Any:
        if not isinstance(obj, dict):
            raise self.fail(path, f"must be an object, got {_kind(obj)}")
        if key not in obj:
            if required:
                raise self.fail(_join(path, key), "missing required field")
            return default
        return obj[key]

    def number(self, value: Any, path: str, positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"must be a number, got {_kind(value)}")
        try:
            value = float(value)
        except OverflowError:  # an integer of hundreds of digits
            raise self.fail(
                path, f"must be at most {MAX_MAGNITUDE:g} in size, got an integer too large for a float"
            ) from None
        if not math.isfinite(value):
            raise self.fail(path, f"must be finite, got {value}")
        if abs(value) > MAX_MAGNITUDE:
            raise self.fail(path, f"must be at most {MAX_MAGNITUDE:g} in size (metres or radians), got {value:g}")
        if positive and value <= 0:
            raise self.fail(path, f"must be positive, got {value}")
        return value

    def vector(self, value: Any, n: int | None, path: str, positive: bool = False) -> tuple[float, ...]:
        """A list of ``n`` numbers (None: of any length but 0)."""
        if not isinstance(value, (list, tuple)):
            raise self.fail(path, f"must be a list of {n or 'joint'} numbers, got {_kind(value)}")
        if (n is not None and len(value) != n) or not value:
            raise self.fail(path, f"must have {n or 'some'} numbers, got {len(value)}")
        return tuple(self.number(v, f"{path}[{i}]", positive) for i, v in enumerate(value))

    def quaternion(self, value: Any, path: str) -> Quat:
        q = self.vector(value, 4, path)
        norm = math.sqrt(sum(v * v for v in q))
        if norm < 1e-6:
            raise self.fail(path, "quaternion (x, y, z, w) must not be zero")
        return tuple(v / norm for v in q)  # type: ignore[return-value]

    def optional_string(self, value: Any, path: str) -> str | None:
        return None if value is None else self.string(value, path)

    def string(self, value: Any, path: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(path, f"must be a non-empty string, got {_kind(value)}")
        return value


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return f"boolean {value}"
    if isinstance(value, (int, float)):
        return f"number {value}"
    if isinstance(value, str):
        return f"string {value!r}" if len(value) < 40 else "a string"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


_OBSTACLE_FIELDS = {
    "box": {"type", "name", "position", "quaternion_xyzw", "size"},
    "cylinder": {"type", "name", "position", "quaternion_xyzw", "radius", "height"},
    "sphere": {"type", "name", "position", "quaternion_xyzw", "radius"},
}


def _obstacle(r: _Reader, obj: Any, path: str, index: int) -> Obstacle:
    kind = r.get(obj, "type", path)
    if not isinstance(kind, str) or kind not in _OBSTACLE_FIELDS:
        raise r.fail(_join(path, "type"), f"unknown obstacle type {kind!r}; expected one of box, cylinder, sphere")
    unknown = set(obj) - _OBSTACLE_FIELDS[kind]
    if unknown:
        raise r.fail(path, f"unknown field(s) for a {kind}: {', '.join(sorted(unknown))}")
    name = r.string(r.get(obj, "name", path, required=False, default=f"{kind}{index}"), _join(path, "name"))
    position = r.vector(r.get(obj, "position", path), 3, _join(path, "position"))
    quat_default = [0.0, 0.0, 0.0, 1.0]
    quaternion = r.quaternion(
        r.get(obj, "quaternion_xyzw", path, required=kind != "sphere", default=quat_default),
        _join(path, "quaternion_xyzw"),
    )
    if kind == "box":
        size = r.vector(r.get(obj, "size", path), 3, _join(path, "size"), positive=True)
        return Box(name, position, quaternion, size)  # type: ignore[arg-type]
    radius = r.number(r.get(obj, "radius", path), _join(path, "radius"), positive=True)
    if kind == "cylinder":
        height = r.number(r.get(obj, "height", path), _join(path, "height"), positive=True)
        return Cylinder(name, position, quaternion, radius, height)  # type: ignore[arg-type]
    return Sphere(name, position, radius, quaternion)  # type: ignore[arg-type]


def _attached(r: _Reader, obj: Any, path: str, index: int) -> Attached:
    if not isinstance(obj, dict):
        raise r.fail(path, f"must be an object, got {_kind(obj)}")
    if obj.get("type") != "box":
        raise r.fail(_join(path, "type"), f"attached objects must be boxes, got {obj.get('type')!r}")
    link = r.optional_string(obj.get("link"), _join(path, "link"))
    box = _obstacle(r, {k: v for k, v in obj.items() if k != "link"}, path, index)
    return Attached(link, box)  # type: ignore[arg-type]


def _joints(r: _Reader, value: Any, path: str, dof: int | None) -> Joints:
    """``dof`` numbers; None (a robot of the scene's own): any number, which the robot checks on loading."""
    return r.vector(value, dof, path)


def _goal(r: _Reader, obj: Any, path: str, dof: int | None) -> Goal:
    if isinstance(obj, dict) and "joints" in obj:
        extra = set(obj) - {"joints"}
        if extra:
            raise r.fail(path, f"a joint goal has only 'joints'; unexpected: {', '.join(sorted(extra))}")
        return JointGoal(_joints(r, obj["joints"], _join(path, "joints"), dof))
    if isinstance(obj, dict) and "position" in obj:
        extra = set(obj) - {"position", "quaternion_xyzw", "link", "candidates"}
        if extra:
            raise r.fail(path, f"unknown field(s) for a pose goal: {', '.join(sorted(extra))}")
        candidates = r.get(obj, "candidates", path, required=False, default=[])
        if not isinstance(candidates, list):
            raise r.fail(_join(path, "candidates"), f"must be a list of joint vectors, got {_kind(candidates)}")
        return PoseGoal(
            position=r.vector(obj["position"], 3, _join(path, "position")),  # type: ignore[arg-type]
            quaternion_xyzw=r.quaternion(r.get(obj, "quaternion_xyzw", path), _join(path, "quaternion_xyzw")),
            link=r.optional_string(obj.get("link"), _join(path, "link")),
            candidates=tuple(_joints(r, c, f"{path}.candidates[{i}]", dof) for i, c in enumerate(candidates)),
        )
    raise r.fail(path, 'must be {"joints": [one number a joint]} or {"position": [...], "quaternion_xyzw": [...]}')


def _robot_file(r: _Reader, value: Any, path: str, source: str) -> str | None:
    """A file the scene names: relative to the scene's folder where it is there."""
    if value is None:
        return None
    name = r.string(value, path)
    if not Path(name).is_absolute() and Path(source).parent.joinpath(name).exists():
        return str(Path(source).parent / name)
    return name


def scene_from_dict(data: Any, source: str = "<memory>", name: str | None = None) -> Scene:
    """Build a :class:`Scene` from parsed JSON, checking every field."""
    r = _Reader(source)
    if not isinstance(data, dict):
        raise r.fail("", f"the top level must be an object, got {_kind(data)}")
    fmt = data.get("format", FORMAT)
    if fmt != FORMAT:
        raise r.fail("format", f"unsupported format {fmt!r}; this version reads {FORMAT!r}")
    unknown = set(data) - {"format", "name", "robot", "obstacles", "start", "goal", "meta"}
    if unknown:
        raise r.fail("", f"unknown top-level field(s): {', '.join(sorted(unknown))}")
    default_name = name or Path(source).stem
    scene_name = r.string(r.get(data, "name", "", required=False, default=default_name), "name")

    robot_obj = r.get(data, "robot", "", required=False, default={})
    if not isinstance(robot_obj, dict):
        raise r.fail("robot", f"must be an object, got {_kind(robot_obj)}")
    unknown = set(robot_obj) - {"card", "urdf", "spheres", "tool_link", "finger_opening", "attached"}
    if unknown:
        raise r.fail("robot", f"unknown field(s): {', '.join(sorted(unknown))}")
    card = _robot_file(r, robot_obj.get("card"), "robot.card", source)
    if card is not None and {"urdf", "spheres"} & set(robot_obj):
        raise r.fail("robot.card", "a prepared robot names its URDF and spheres itself: give card, or urdf and spheres")
    urdf, spheres = (_robot_file(r, robot_obj.get(key), f"robot.{key}", source) for key in ("urdf", "spheres"))
    tool_link = r.optional_string(robot_obj.get("tool_link"), "robot.tool_link")
    ready = None
    if card is not None:
        from .robot_card import load_card

        try:
            prepared = load_card(card)
        except (OSError, ValueError) as e:
            raise r.fail("robot.card", str(e)) from None
        urdf, spheres, tool_link = str(prepared.urdf), str(prepared.spheres), tool_link or prepared.tool_link
        ready = prepared.ready
    dof = ARM_DOF if urdf is None else None  # another robot's joint count is its URDF's
    opening = r.number(robot_obj.get("finger_opening", DEFAULT_FINGER_OPENING), "robot.finger_opening")
    if not 0.0 <= opening <= MAX_FINGER_OPENING:
        raise r.fail("robot.finger_opening", f"must be within [0, {MAX_FINGER_OPENING}] m per finger, got {opening}")

    attached_obj = robot_obj.get("attached", [])
    if not isinstance(attached_obj, list):
        raise r.fail("robot.attached", f"must be a list, got {_kind(attached_obj)}")
    attached = tuple(_attached(r, a, f"robot.attached[{i}]", i) for i, a in enumerate(attached_obj))

    obstacles_obj = r.get(data, "obstacles", "", required=False, default=[])
    if not isinstance(obstacles_obj, list):
        raise r.fail("obstacles", f"must be a list, got {_kind(obstacles_obj)}")
    obstacles = tuple(_obstacle(r, o, f"obstacles[{i}]", i) for i, o in enumerate(obstacles_obj))
    names = [o.name for o in obstacles]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise r.fail("obstacles", f"obstacle names must be unique; repeated: {', '.join(duplicates)}")

    meta = r.get(data, "meta", "", required=False, default={})
    if not isinstance(meta, dict):
        raise r.fail("meta", f"must be an object, got {_kind(meta)}")
    return Scene(
        name=scene_name,
        obstacles=obstacles,
        start=_joints(r, r.get(data, "start", ""), "start", dof),
        goal=_goal(r, r.get(data, "goal", ""), "goal", dof),
        robot=RobotSetup(urdf, opening, attached, spheres, tool_link, card, ready),
        source=source,
        meta=meta,
    )


def read_text(path: str | Path) -> str:
    """Read a UTF-8 text file, turning every OS or decoding failure into a SceneError."""
    path = Path(path)
    try:
        return path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise SceneError(str(path), "", "file not found") from None
    except IsADirectoryError:
        raise SceneError(str(path), "", "is a directory, expected a file") from None
    except PermissionError:
        raise SceneError(str(path), "", "permission denied") from None
    except UnicodeDecodeError as e:
        raise SceneError(str(path), "", f"not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise SceneError(str(path), "", f"cannot be read: {e.strerror or e}") from None


class _RepeatedKey(ValueError):
    pass


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict:
    """A JSON object's pairs as a dict; a key given twice is refused (json would keep the last, silently)."""
    data = dict(pairs)
    if len(data) < len(pairs):
        repeated = next(k for k, n in Counter(k for k, _ in pairs).items() if n > 1)
        raise _RepeatedKey(f"the key {repeated!r} is given twice in one object")
    return data


def load_scene(path: str | Path) -> Scene:
    """Read and check a scene JSON file."""
    text = read_text(path)
    try:
        data = json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as e:
        raise SceneError(str(path), "", f"invalid JSON at line {e.lineno} column {e.colno}: {e.msg}") from None
    except RecursionError:  # the parser recurses once a nested list or object
        raise SceneError(str(path), "", "invalid JSON: nested too deeply") from None
    except _RepeatedKey as e:
        raise SceneError(str(path), "", f"invalid JSON: {e}") from None
    except ValueError:  # Python's limit on the digits of an integer it converts (4,300)
        raise SceneError(str(path), "", "invalid JSON: a number with thousands of digits") from None
    return scene_from_dict(data, source=str(path))


# ----------------------------------------------------------------------------- writing


def _obstacle_dict(o: Obstacle) -> dict:
    if isinstance(o, Box):
        return {
            "type": "box",
            "name": o.name,
            "position": list(o.position),
            "quaternion_xyzw": list(o.quaternion_xyzw),
            "size": list(o.size),
        }
    if isinstance(o, Cylinder):
        return {
            "type": "cylinder",
            "name": o.name,
            "position": list(o.position),
            "quaternion_xyzw": list(o.quaternion_xyzw),
            "radius": o.radius,
            "height": o.height,
        }
    return {"type": "sphere", "name": o.name, "position": list(o.position), "radius": o.radius}


def scene_to_dict(scene: Scene) -> dict:
    """The JSON form of a scene; ``scene_from_dict(scene_to_dict(s))`` equals ``s`` but for ``source``."""
    if isinstance(scene.goal, JointGoal):
        goal: dict = {"joints": list(scene.goal.joints)}
    else:
        goal = {"position": list(scene.goal.position), "quaternion_xyzw": list(scene.goal.quaternion_xyzw)}
        if scene.goal.link is not None:
            goal["link"] = scene.goal.link
        if scene.goal.candidates:
            goal["candidates"] = [list(c) for c in scene.goal.candidates]
    robot: dict = {"finger_opening": scene.robot.finger_opening}
    for key in ("card", "tool_link") if scene.robot.card is not None else ("urdf", "spheres", "tool_link"):
        if getattr(scene.robot, key) is not None:
            robot[key] = getattr(scene.robot, key)
    if scene.robot.attached:
        robot["attached"] = [
            {**_obstacle_dict(a.box), **({} if a.link is None else {"link": a.link})} for a in scene.robot.attached
        ]
    out = {
        "format": FORMAT,
        "name": scene.name,
        "robot": robot,
        "obstacles": [_obstacle_dict(o) for o in scene.obstacles],
        "start": list(scene.start),
        "goal": goal,
    }
    if scene.meta:
        out["meta"] = scene.meta
    return out


def save_scene(scene: Scene, path: str | Path) -> None:
    Path(path).write_text(json.dumps(scene_to_dict(scene), indent=2) + "\n", encoding="utf-8")
