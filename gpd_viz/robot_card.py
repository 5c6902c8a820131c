"""A prepared robot: the folder that ``python -m gpd_viz robot prepare URDF --out robots/NAME`` writes.

    robots/NAME/robot.json    the card: its URDF, joints and limits, tool link, fingers, ready pose,
                              sphere counts and self-collision pairs
    robots/NAME/spheres.json  its collision spheres (:mod:`gpd_viz.sphere_fit`), spheres.txt their report

A URDF inside ``pybullet_data`` is named ``pybullet_data:RELATIVE/PATH`` in the card, so that the folder works
wherever pybullet is installed; any other URDF by its path relative to the card's folder, or absolute. A
scene (``robot.card``), ``datagen --robot`` and the other commands then take the folder.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from .scene import Attached, RobotSetup

FORMAT = "gpd_viz.robot/1"
CARD = "robot.json"
SPHERES = "spheres.json"
PYBULLET_DATA = "pybullet_data:"


def _pybullet_data() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()).resolve()


def urdf_reference(urdf: Path, folder: Path) -> str:
    """How the card names ``urdf``: inside pybullet_data by that prefix, else relative to ``folder`` if it is
    below it, else absolute."""
    urdf = urdf.resolve()
    for base, prefix in ((_pybullet_data(), PYBULLET_DATA), (folder.resolve(), "")):
        if urdf.is_relative_to(base):
            return prefix + urdf.relative_to(base).as_posix()
    return str(urdf)


def resolve_urdf(reference: str, folder: Path) -> Path:
    if reference.startswith(PYBULLET_DATA):
        return _pybullet_data() / reference.removeprefix(PYBULLET_DATA)
    return folder / reference  # an absolute reference stays itself


@dataclass(frozen=True)
class RobotCard:
    folder: Path
    name: str
    urdf: Path  # resolved
    joints: tuple[str, ...]
    limits: tuple[tuple[float, float], ...]
    tool_link: str
    fingers: tuple[str, ...]
    ready: tuple[float, ...]

    @property
    def spheres(self) -> Path:
        return self.folder / SPHERES

    def setup(self, finger_opening: float = 0.0, attached: tuple[Attached, ...] = ()) -> RobotSetup:
        """The scene's robot fields for this robot."""
        return RobotSetup(
            str(self.urdf), finger_opening, attached, str(self.spheres), self.tool_link, str(self.folder), self.ready
        )


def prepare_robot(
    urdf: Path, out: Path, *, excess: float | None = None, tool_link: str | None = None, log=print
) -> RobotCard:
    """Fit the spheres of ``urdf`` (obstacle spheres within ``excess`` of the hulls; None: the coarse set),
    estimate its self-collision pairs and write the folder ``out``. ValueError names what the URDF lacks."""
    from .collision import self_collision_pairs
    from .robot import Robot, read_chain
    from .sphere_fit import check_excess, fit_robot, format_report, report, sphere_document

    urdf = Path(urdf)
    check_excess(excess)
    chain = read_chain(urdf)  # refuses, by name, an arm the planner cannot move
    out.mkdir(parents=True, exist_ok=True)
    log(f"{urdf.name}: {chain.dof} joints ({', '.join(chain.joints)}), fitting collision spheres")
    sets = fit_robot(urdf, excess)
    text = format_report(report(urdf, sets))
    (out / SPHERES).write_text(json.dumps(sphere_document(urdf, sets, excess), indent=1) + "\n")
    (out / SPHERES).with_suffix(".txt").write_text(text + "\n")
    log(text)
    robot = Robot(urdf, 0.0, spheres=out / SPHERES, tool_link=tool_link)
    pairs = len(self_collision_pairs(robot)[0])
    card = {
        "format": FORMAT,
        "name": out.name,
        "urdf": urdf_reference(urdf, out),
        "joints": list(robot.joint_names),
        "limits": [list(lim) for lim in robot.chain.limits],
        "tool_link": robot.tool_link,
        "fingers": list(robot.chain.fingers),
        "ready": list(robot.ready),
        "spheres": {"file": SPHERES, "obstacle": robot.obstacle_spheres, "excess_m": excess, "self_pairs": pairs},
    }
    (out / CARD).write_text(json.dumps(card, indent=1) + "\n")
    log(f"wrote {out / CARD}: {robot.obstacle_spheres} obstacle spheres, {pairs} self-collision sphere pairs")
    return load_card(out)


def load_card(folder: str | Path) -> RobotCard:
    """The card of a prepared robot folder; ValueError naming the file and field for what is wrong, and for a
    URDF whose joints are no longer the card's."""
    from .robot import read_chain

    folder = Path(folder)
    path = folder / CARD
    if not path.is_file():
        raise FileNotFoundError(
            f"{path} not found: prepare the robot with python -m gpd_viz robot prepare URDF --out {folder}"
        )
    try:
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path}: not a readable card ({e})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{path}: format must be {FORMAT!r}")

    def field(name: str, kind: type):
        value = data.get(name)
        if not isinstance(value, kind):
            raise ValueError(f"{path}: {name}: must be a {kind.__name__}, got {type(value).__name__}")
        return value

    urdf = resolve_urdf(field("urdf", str), folder)
    joints = tuple(field("joints", list))
    chain = read_chain(urdf)
    if chain.joints != joints:
        raise ValueError(f"{path}: joints {list(joints)} are not {urdf.name}'s {list(chain.joints)}; prepare it again")
    if not (folder / SPHERES).is_file():
        raise FileNotFoundError(f"{folder / SPHERES} not found: prepare the robot again")
    ready = tuple(field("ready", list))
    if len(ready) != len(joints):
        raise ValueError(f"{path}: ready: {len(ready)} values for {len(joints)} joints")
    for i, (value, name, (low, high)) in enumerate(zip(ready, joints, chain.limits)):
        # ready seeds IK and the data's neutral poses: it must be a pose of the arm
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
            raise ValueError(
                f"{path}: ready[{i}]: must be a number within {name}'s limits [{low}, {high}], got {value!r}"
            )
    ready = tuple(float(v) for v in ready)
    return RobotCard(
        folder=folder,
        name=field("name", str),
        urdf=urdf,
        joints=joints,
        limits=chain.limits,
        tool_link=field("tool_link", str),
        fingers=tuple(field("fingers", list)),
        ready=ready,
    )
