"""Problems written by others: MoveIt PlanningScene + MotionPlanRequest YAML pairs
(MotionBenchMaker) and robometrics problem files, read as they are, plus discovery
of problem sets from paths given on the command line.

Everything read here becomes a :class:`~gpd_viz.scene.Scene`; a malformed file
raises :class:`~gpd_viz.scene.SceneError` naming the file and field.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from .scene import (
    ARM_DOF,
    DEFAULT_FINGER_OPENING,
    FINGER_JOINTS,
    Box,
    Cylinder,
    JointGoal,
    Obstacle,
    PoseGoal,
    RobotSetup,
    Scene,
    SceneError,
    Sphere,
    _kind,
    _Reader,
    load_scene,
    read_text,
)

_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)  # the C loader is 10x faster
ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, ARM_DOF + 1))


# What --scene / --problems take, for the error that meets anything else.
FORMATS = (
    "a scene .json, a MoveIt requestNNNN.yaml (its sceneNNNN.yaml beside it), a robometrics .yaml, or a folder of these"
)


@dataclass(frozen=True)
class Problem:
    set: str  # problem set, e.g. "box_panda" or "dresser"
    name: str  # problem within the set, e.g. "0001"
    scene: Scene
    key: str | None = None  # what picks it out of scene.source when that file holds several (robometrics)

    @property
    def id(self) -> str:
        return f"{self.set}/{self.name}"


def _load_yaml(path: Path) -> Any:
    text = read_text(path)
    try:
        return yaml.load(text, Loader=_YAML_LOADER)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f" at line {mark.line + 1} column {mark.column + 1}" if mark else ""
        raise SceneError(str(path), "", f"invalid YAML{where}: {getattr(e, 'problem', None) or e}") from None


# ----------------------------------------------------------------------------- quaternion helpers


def _quat_mul_xyzw(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def _quat_rotate_xyzw(q, v):
    x, y, z, w = q
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (x, y, z)
    ux = (y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0])
    uux = (y * ux[2] - z * ux[1], z * ux[0] - x * ux[2], x * ux[1] - y * ux[0])
    return tuple(v[i] + 2 * w * ux[i] + 2 * uux[i] for i in range(3))


# ----------------------------------------------------------------------------- MoveIt


def _moveit_pose(r: _Reader, obj: Any, path: str):
    position = r.vector(r.get(obj, "position", path), 3, f"{path}.position")
    orientation = r.get(obj, "orientation", path)
    if isinstance(orientation, dict):  # MoveIt's own dump writes {x, y, z, w}
        orientation = [r.get(orientation, k, f"{path}.orientation") for k in "xyzw"]
    return position, r.quaternion(orientation, f"{path}.orientation")


def _moveit_obstacles(r: _Reader, scene: Any) -> list[Obstacle]:
    world = r.get(scene, "world", "", required=False, default={}) or {}
    objects = r.get(world, "collision_objects", "world", required=False, default=[]) or []
    if not isinstance(objects, list):
        raise r.fail("world.collision_objects", "must be a list")
    out: list[Obstacle] = []
    for i, obj in enumerate(objects):
        path = f"world.collision_objects[{i}]"
        oid = str(r.get(obj, "id", path, required=False, default=f"object{i}"))
        frame = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        if obj.get("pose") is not None:
            frame = _moveit_pose(r, obj["pose"], f"{path}.pose")
        primitives = r.get(obj, "primitives", path, required=False, default=[]) or []
        poses = r.get(obj, "primitive_poses", path, required=False, default=[]) or []
        for key, value in (("primitives", primitives), ("primitive_poses", poses)):
            if not isinstance(value, list):
                raise r.fail(f"{path}.{key}", f"must be a list, got {_kind(value)}")
        if len(primitives) != len(poses):
            raise r.fail(path, f"{len(primitives)} primitives but {len(poses)} primitive_poses")
        if obj.get("meshes"):
            raise r.fail(f"{path}.meshes", "mesh collision objects are not supported; use primitives")
        for k, (prim, pose) in enumerate(zip(primitives, poses)):
            ppath = f"{path}.primitives[{k}]"
            local_p, local_q = _moveit_pose(r, pose, f"{path}.primitive_poses[{k}]")
            rotated = _quat_rotate_xyzw(frame[1], local_p)
            position = tuple(frame[0][j] + rotated[j] for j in range(3))
            quaternion = _quat_mul_xyzw(frame[1], local_q)
            name = oid if len(primitives) == 1 else f"{oid}/{k}"
            kind = r.get(prim, "type", ppath)
            dims = r.get(prim, "dimensions", ppath)
            if kind == "box":
                size = r.vector(dims, 3, f"{ppath}.dimensions", positive=True)
                out.append(Box(name, position, quaternion, size))  # type: ignore[arg-type]
            elif kind == "cylinder":  # MoveIt: [height, radius]
                height, radius = r.vector(dims, 2, f"{ppath}.dimensions", positive=True)
                out.append(Cylinder(name, position, quaternion, radius, height))  # type: ignore[arg-type]
            elif kind == "sphere":
                (radius,) = r.vector(dims, 1, f"{ppath}.dimensions", positive=True)
                out.append(Sphere(name, position, radius, quaternion))  # type: ignore[arg-type]
            else:
                raise r.fail(f"{ppath}.type", f"unsupported primitive type {kind!r}; expected box, cylinder or sphere")
    return out


def _named_joints(r: _Reader, names: Any, positions: Any, path: str) -> dict[str, float]:
    if not isinstance(names, list) or not isinstance(positions, list):
        raise r.fail(path, "joint_state needs lists 'name' and 'position'")
    if len(names) != len(positions):
        raise r.fail(path, f"{len(names)} joint names but {len(positions)} positions")
    return {str(n): r.number(p, f"{path}.position[{i}]") for i, (n, p) in enumerate(zip(names, positions))}


def _get_path(r: _Reader, obj: Any, keys: tuple[str, ...]) -> Any:
    path = ""
    for k in keys:
        obj = r.get(obj, k, path)
        path = f"{path}.{k}" if path else k
    return obj


def load_moveit(scene_path: str | Path, request_path: str | Path, name: str | None = None) -> Scene:
    """Read a MoveIt ``PlanningScene`` YAML and its ``MotionPlanRequest`` YAML.

    The request's start state may include the finger joints; their opening is kept
    (MotionBenchMaker uses 0.065 per finger, beyond the URDF's 0.04 limit).
    """
    scene_path, request_path = Path(scene_path), Path(request_path)
    sr = _Reader(str(scene_path))
    scene_data = _load_yaml(scene_path)
    if not isinstance(scene_data, dict):
        raise sr.fail("", "a MoveIt PlanningScene must be a mapping")
    obstacles = _moveit_obstacles(sr, scene_data)

    rr = _Reader(str(request_path))
    request = _load_yaml(request_path)
    if not isinstance(request, dict):
        raise rr.fail("", "a MoveIt MotionPlanRequest must be a mapping")
    js = _get_path(rr, request, ("start_state", "joint_state"))
    if not isinstance(js, dict):
        raise rr.fail("start_state.joint_state", f"must be an object with 'name' and 'position', got {_kind(js)}")
    joints = _named_joints(rr, js.get("name"), js.get("position"), "start_state.joint_state")
    missing = [j for j in ARM_JOINTS if j not in joints]
    if missing:
        raise rr.fail("start_state.joint_state.name", f"missing arm joint(s): {', '.join(missing)}")
    start = tuple(joints[j] for j in ARM_JOINTS)
    fingers = [joints[f] for f in FINGER_JOINTS if f in joints]
    opening = max(fingers) if fingers else DEFAULT_FINGER_OPENING

    constraints = rr.get(request, "goal_constraints", "")
    if not isinstance(constraints, list) or not constraints:
        raise rr.fail("goal_constraints", "must be a non-empty list")
    jc = rr.get(constraints[0], "joint_constraints", "goal_constraints[0]", required=False, default=None)
    if not jc:
        raise rr.fail("goal_constraints[0].joint_constraints", "only joint-space goals are supported; none given")
    if not isinstance(jc, list):
        raise rr.fail("goal_constraints[0].joint_constraints", f"must be a list, got {_kind(jc)}")
    goal = {}
    for i, c in enumerate(jc):
        path = f"goal_constraints[0].joint_constraints[{i}]"
        goal[str(rr.get(c, "joint_name", path))] = rr.number(rr.get(c, "position", path), f"{path}.position")
    missing = [j for j in ARM_JOINTS if j not in goal]
    if missing:
        raise rr.fail("goal_constraints[0].joint_constraints", f"missing arm joint(s): {', '.join(missing)}")
    return Scene(
        name=name or request_path.stem,
        obstacles=tuple(obstacles),
        start=start,
        goal=JointGoal(tuple(goal[j] for j in ARM_JOINTS)),
        robot=RobotSetup(None, opening),
        source=str(request_path),
    )


# ----------------------------------------------------------------------------- robometrics


def _pose_xyz_wxyz(r: _Reader, value: Any, path: str):
    v = r.vector(value, 7, path)
    w, x, y, z = v[3:]
    return v[:3], r.quaternion([x, y, z, w], path)


def _robometrics_scene(r: _Reader, data: Any, path: str, name: str) -> Scene:
    obstacles: list[Obstacle] = []
    obs = r.get(data, "obstacles", path, required=False, default={}) or {}
    if not isinstance(obs, dict):
        raise r.fail(f"{path}.obstacles", f"must be a mapping of obstacle kinds, got {_kind(obs)}")
    for kind, items in obs.items():
        if not isinstance(items, dict):
            raise r.fail(f"{path}.obstacles.{kind}", "must be a mapping of named obstacles")
        for oname, o in items.items():
            opath = f"{path}.obstacles.{kind}.{oname}"
            position, quaternion = _pose_xyz_wxyz(r, r.get(o, "pose", opath), f"{opath}.pose")
            if kind == "cuboid":
                size = r.vector(r.get(o, "dims", opath), 3, f"{opath}.dims", positive=True)
                obstacles.append(Box(str(oname), position, quaternion, size))  # type: ignore[arg-type]
            elif kind == "cylinder":
                radius = r.number(r.get(o, "radius", opath), f"{opath}.radius", positive=True)
                height = r.number(r.get(o, "height", opath), f"{opath}.height", positive=True)
                obstacles.append(Cylinder(str(oname), position, quaternion, radius, height))  # type: ignore[arg-type]
            elif kind == "sphere":
                radius = r.number(r.get(o, "radius", opath), f"{opath}.radius", positive=True)
                obstacles.append(Sphere(str(oname), position, radius, quaternion))  # type: ignore[arg-type]
            else:
                raise r.fail(
                    f"{path}.obstacles.{kind}", f"unknown obstacle kind {kind!r}; expected cuboid, cylinder, sphere"
                )
    start = r.vector(r.get(data, "start", path), ARM_DOF, f"{path}.start")
    pose = r.get(data, "goal_pose", path)
    goal_ik = r.get(data, "goal_ik", path, required=False, default=[]) or []
    if not isinstance(goal_ik, list):
        raise r.fail(f"{path}.goal_ik", f"must be a list of joint vectors, got {_kind(goal_ik)}")
    q_wxyz = r.vector(r.get(pose, "quaternion_wxyz", f"{path}.goal_pose"), 4, f"{path}.goal_pose.quaternion_wxyz")
    goal = PoseGoal(
        position=r.vector(r.get(pose, "position_xyz", f"{path}.goal_pose"), 3, f"{path}.goal_pose.position_xyz"),  # type: ignore[arg-type]
        quaternion_xyzw=r.quaternion([*q_wxyz[1:], q_wxyz[0]], f"{path}.goal_pose.quaternion_wxyz"),
        link=r.string(pose.get("frame", "panda_hand"), f"{path}.goal_pose.frame"),
        candidates=tuple(r.vector(c, ARM_DOF, f"{path}.goal_ik[{i}]") for i, c in enumerate(goal_ik)),
    )
    return Scene(name, tuple(obstacles), start, goal, RobotSetup(), r.source)


def load_robometrics(path: str | Path) -> list[Problem]:
    """Read a robometrics problem file: ``{set_name: [problem, ...]}``."""
    path = Path(path)
    r = _Reader(str(path))
    data = _load_yaml(path)
    if not isinstance(data, dict) or not all(isinstance(items, list) for items in data.values()):
        raise r.fail("", f"not a robometrics file ({{set name: [problem, ...]}}); expected {FORMATS}")
    problems = []
    for set_name, items in data.items():
        for i, item in enumerate(items):
            name = f"{i:04d}"
            scene = _robometrics_scene(r, item, f"{set_name}[{i}]", name)
            problems.append(Problem(f"{path.stem}/{set_name}", name, scene, key=f"{set_name}/{name}"))
    return problems


# ----------------------------------------------------------------------------- discovery

_REQUEST = re.compile(r"^request(\w+)\.ya?ml$")
_SCENE = re.compile(r"^scene(\w+)\.ya?ml$")


def _moveit_set(folder: Path, errors: list[SceneError] | None) -> list[Problem]:
    problems = []
    for request in sorted(folder.iterdir()):
        m = _REQUEST.match(request.name)
        if not m:
            continue
        problems.extend(_collect(errors, functools.partial(_moveit_problem, request)))
    return problems


def _moveit_problem(request: Path) -> list[Problem]:
    """The problem of one MoveIt request, its PlanningScene found beside it; named as in its set."""
    name = _REQUEST.match(request.name).group(1)
    scene = request.with_name(f"scene{name}{request.suffix}")
    return [Problem(request.absolute().parent.name, name, _moveit_pair(scene, request, name))]


def _moveit_pair(scene: Path, request: Path, name: str) -> Scene:
    if not scene.exists():
        raise SceneError(str(request), "", f"no matching PlanningScene file {scene.name}")
    return load_moveit(scene, request, name=name)


def _collect(errors: list[SceneError] | None, load) -> list[Problem]:
    """Run a loader; with an error list, record its SceneError and go on instead of raising."""
    if errors is None:
        return load()
    try:
        return load()
    except SceneError as e:
        errors.append(e)
        return []


def _is_robometrics(path: Path) -> bool:
    return path.suffix in (".yaml", ".yml") and not path.name.startswith(("scene", "request"))


def _json_problem(path: Path, set_name: str) -> list[Problem]:
    scene = load_scene(path)
    return [Problem(set_name, scene.name, scene)]


def first_of_each_set(problems: list[Problem], count: int | None) -> list[Problem]:
    """At most ``count`` problems of each set (all with None), in their order: what ``bench --limit`` plans."""
    seen: dict[str, int] = {}
    kept = []
    for p in problems:
        seen[p.set] = seen.get(p.set, 0) + 1
        if count is None or seen[p.set] <= count:
            kept.append(p)
    return kept


def load_problems(path: str | Path, errors: list[SceneError] | None = None) -> list[Problem]:
    """All problems under ``path``: a scene JSON file, a MoveIt request YAML file (its
    PlanningScene beside it, named ``sceneNNNN`` for ``requestNNNN``), a robometrics YAML file, a folder
    of scene JSON files (one set), a folder of MoveIt request/scene pairs (one set),
    or a folder of such folders (one set each).

    A malformed file raises :class:`SceneError`; when ``errors`` is a list, the error
    is appended to it instead and the other files are still read.
    """
    path = Path(path)
    if not path.exists():  # a name with a suffix was meant as a file
        missing = "file not found" if path.suffix else "no such file or folder"
        return _collect(errors, lambda: _raise(SceneError(str(path), "", missing)))
    if path.is_file():
        if path.suffix == ".json":
            return _collect(errors, lambda: _json_problem(path, path.parent.name or "scenes"))
        if _REQUEST.match(path.name):
            return _collect(errors, lambda: _moveit_problem(path))
        if _is_robometrics(path):
            return _collect(errors, lambda: load_robometrics(path))
        if m := _SCENE.match(path.name):
            problem = f"a MoveIt PlanningScene holds no start or goal; open its request{m.group(1)}{path.suffix}"
        else:
            problem = f"not a problem file; expected {FORMATS}"
        return _collect(errors, lambda: _raise(SceneError(str(path), "", problem)))
    entries = sorted(path.iterdir())
    if any(_REQUEST.match(e.name) for e in entries):
        return _moveit_set(path, errors)
    errors_before = len(errors) if errors is not None else 0
    problems: list[Problem] = []
    for e in entries:
        if e.is_file() and e.suffix == ".json":
            problems.extend(_collect(errors, lambda e=e: _json_problem(e, path.name)))
    for e in entries:
        if e.is_dir():
            problems.extend(load_problems(e, errors))
        elif _is_robometrics(e):
            problems.extend(_collect(errors, lambda e=e: load_robometrics(e)))
    if not problems and (errors is None or len(errors) == errors_before):
        return _collect(
            errors,
            lambda: _raise(SceneError(str(path), "", f"no problems found; expected {FORMATS}")),
        )
    return problems


def _raise(error: SceneError):
    raise error


# ----------------------------------------------------------------------------- one problem of a set


@dataclass(frozen=True)
class Selection:
    """The problem a user named, among the problems of its set (for a MoveIt request: those beside it)."""

    problems: list[Problem]
    index: int
    skipped: list[SceneError]  # files of the set that could not be read

    @property
    def problem(self) -> Problem:
        return self.problems[self.index]


def problem_labels(problems: list[Problem]) -> list[str]:
    """Names that tell the problems apart: each problem's name, or ``set/name`` where names repeat."""
    names = [p.name for p in problems]
    return names if len(set(names)) == len(names) else [p.id for p in problems]


def find_problem(problems: list[Problem], key: str, source: str) -> int:
    """The index of the problem ``key`` names: its name or a tail of ``set/name`` (``box_panda/0007``),
    else a 0-based index. A key that names none raises :class:`SceneError` listing some that exist."""
    hits = [i for i, p in enumerate(problems) if f"/{p.id}".endswith(f"/{key}")]
    if len(hits) == 1:
        return hits[0]
    if hits:
        named = ", ".join(problems[i].id for i in hits[:4]) + (", ..." if len(hits) > 4 else "")
        raise SceneError(source, "--problem", f"{key!r} names {len(hits)} problems ({named}); give set/name")
    if key.isdigit() and int(key) < len(problems):
        return int(key)
    labels = problem_labels(problems)
    shown = ", ".join(labels[:6]) + (f", ... ({len(labels)} in all)" if len(labels) > 6 else "")
    raise SceneError(
        source, "--problem", f"no problem {key!r}; choose a name ({shown}) or an index 0-{len(problems) - 1}"
    )


def open_problem(path: str | Path, key: str | None = None) -> Selection:
    """One problem, as the app opens it: anything :func:`load_problems` reads, and ``key``
    (:func:`find_problem`) to pick one of several; without it, a MoveIt request's own problem
    or the set's first. A MoveIt request brings the problems beside it as its set.

    The named file's errors raise :class:`SceneError`; other files of the set that cannot be
    read are left out and listed in :attr:`Selection.skipped`.
    """
    path = Path(path)
    skipped: list[SceneError] = []
    if path.is_file() and _REQUEST.match(path.name):
        (named,) = load_problems(path)
        problems = load_problems(path.parent, skipped)
        index = next(i for i, p in enumerate(problems) if p.name == named.name)
    else:
        problems = load_problems(path, skipped)
        if not problems:
            raise skipped[0]
        index = 0
    if key is not None:
        index = find_problem(problems, key, str(path))
    return Selection(problems, index, skipped)
