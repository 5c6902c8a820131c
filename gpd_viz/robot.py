"""A serial arm (the Franka Panda by default): URDF, joint limits, batched forward kinematics, collision
spheres (IK: :mod:`gpd_viz.ik`); :func:`scene_robot` builds a scene's robot and checks the scene against it.

The kinematic tree is read with pytorch-kinematics from the URDF (by default ``franka_panda/panda.urdf``
of ``pybullet_data``, the same file pybullet and viser load), and becomes a
:class:`~gpd_viz.kernel.KernelRobot`: the description that the compiled kernel reads
and that this class takes its own constants from. Forward kinematics is then
evaluated by a fused loop over the tree's frames (13 for the Panda) on ``(..., D)`` joint batches:
one 4x4 product per frame, so a call costs about the same for 1 or 5,000
configurations, and it is differentiable. ``tests/test_robot.py`` checks it
against ``pytorch_kinematics.Chain.forward_kinematics`` and against pybullet.

Collision spheres: ``assets/panda_spheres.json``, fitted by :mod:`gpd_viz.sphere_fit`
to the convex hulls of the URDF's collision meshes (the shapes pybullet collides),
so that every hull point lies inside a sphere of its link. The sphere model is
therefore conservative: a configuration whose spheres are clear of an obstacle
is clear under pybullet too. Two sets: obstacle spheres, within 1 cm of the hulls,
and a coarse set for the self-collision pairs, whose count grows with its square.
"""

from __future__ import annotations

import functools
import json
import math
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch

from .geometry import quaternion_xyzw_to_matrix
from .kernel import KernelRobot
from .scene import DEFAULT_FINGER_OPENING, Attached, Box, JointGoal, RobotSetup, Scene, SceneError

ARM_JOINTS = tuple(f"panda_joint{i}" for i in range(1, 8))
READY = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)  # the Panda's usual "ready" pose
SPHERES_FILE = Path(__file__).with_name("assets") / "panda_spheres.json"
FINE_SPHERES_FILE = SPHERES_FILE.with_name("panda_spheres_1cm.json")  # obstacle spheres within 1 cm of the hulls
# How data sets and priors name their robot; this one also stands for every record that names none.
PANDA_RECORD = {"urdf": "pybullet_data:franka_panda/panda.urdf", "joints": list(ARM_JOINTS)}
SPHERES_ENV = "GPD_VIZ_SPHERES"  # names another sphere file for every Robot built without one


def panda_urdf_path() -> Path:
    """``franka_panda/panda.urdf`` from the installed ``pybullet_data`` package."""
    import pybullet_data  # data files only: no banner

    return Path(pybullet_data.getDataPath()) / "franka_panda" / "panda.urdf"


@dataclass(frozen=True)
class _Frame:
    name: str
    parent: int  # index into the frame list, -1 for the root
    origin: tuple  # 4x4 joint origin in the parent frame (nested tuples)
    kind: str  # "fixed", "revolute" or "prismatic"
    axis: tuple[float, float, float]
    arm_index: int  # 0..D-1 for arm joints, -1 otherwise
    mimic_finger: bool  # prismatic finger joints follow the set finger opening


@dataclass(frozen=True)
class Chain:
    """What a URDF's tree gives the planner: the arm's revolute joints from the root to the tool, in that
    order, their limits, the tool link and the prismatic joints (fingers) that are held at a set opening."""

    joints: tuple[str, ...]
    limits: tuple[tuple[float, float], ...]
    tool_link: str
    fingers: tuple[str, ...]

    @property
    def dof(self) -> int:
        return len(self.joints)


def read_chain(urdf: str | Path) -> Chain:
    """The :class:`Chain` of a URDF. ValueError, naming the file and the joint, for a tree the planner
    cannot use: no revolute joint, a continuous joint or one without finite limits, revolute joints on two
    branches, or a prismatic joint on the arm (prismatic joints below it are fingers)."""
    return _read_tree(str(urdf))[1]


def _tool_link(frames: list[_Frame], last_arm: int) -> str:
    """The link after the last arm joint, then down fixed joints while the tree does not branch."""
    k = last_arm
    while True:
        children = [i for i, f in enumerate(frames) if f.parent == k]
        if len(children) != 1 or frames[children[0]].kind != "fixed":
            return frames[k].name
        k = children[0]


def _with_tool(frames: tuple[_Frame, ...], chain: Chain, urdf: str, tool_link: str | None) -> Chain:
    """``chain`` with ``tool_link`` as its tool, which the last arm joint must carry rigidly (through fixed
    joints, or fingers held at their opening); None keeps the URDF's own (:func:`_tool_link`)."""
    if tool_link is None or tool_link == chain.tool_link:
        return chain
    names = [f.name for f in frames]
    if tool_link not in names:
        raise ValueError(f"{urdf}: no link {tool_link!r} for the tool; links: {', '.join(names)}")
    k = names.index(tool_link)
    while k >= 0 and frames[k].arm_index < 0:
        k = frames[k].parent
    if k < 0 or frames[k].arm_index != chain.dof - 1:
        raise ValueError(
            f"{urdf}: tool link {tool_link!r} is not carried by the last joint {chain.joints[-1]!r} alone "
            f"(the URDF's tool is {chain.tool_link!r})"
        )
    return replace(chain, tool_link=tool_link)


def _kinematics_only(urdf: bytes) -> tuple[str, list[str]]:
    """The URDF without its transmission and simulator elements, which the kinematics do not use and which
    pytorch-kinematics' parser fails on in some robots' files (xArm's ``<mechanicalReduction>``), and the
    names of its continuous joints (which that parser reads as revolute)."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as e:
        raise ValueError(f"not XML ({e})") from None
    for child in [c for c in root if c.tag in ("transmission", "gazebo")]:
        root.remove(child)
    _check_tree(root)
    continuous = [j.get("name", "?") for j in root.iter("joint") if j.get("type") == "continuous"]
    return ET.tostring(root, encoding="unicode"), continuous


def _check_tree(root) -> None:
    """ValueError, naming the link or joint, for a URDF whose links do not form one tree, or whose joint
    axes and origins are not finite: the parser drops such joints, or fails deep inside, without a name."""
    links = [link.get("name") for link in root.findall("link")]
    repeated = sorted({n for n in links if links.count(n) > 1})
    if repeated:
        raise ValueError(f"link {repeated[0]!r} is defined twice")
    parent_of: dict[str, str] = {}
    for joint in root.findall("joint"):
        name = joint.get("name", "?")
        ends = {}
        for end in ("parent", "child"):
            element = joint.find(end)
            ends[end] = None if element is None else element.get("link")
            if ends[end] not in links:
                raise ValueError(f"joint {name!r}: {end} link {ends[end]!r} is not defined")
        if ends["child"] in parent_of:
            raise ValueError(f"link {ends['child']!r} is the child of two joints (a loop, or a second parent)")
        parent_of[ends["child"]] = ends["parent"]
        for tag, attribute in (("axis", "xyz"), ("origin", "xyz"), ("origin", "rpy")):
            element = joint.find(tag)
            if element is None or element.get(attribute) is None:
                continue
            try:
                values = [float(v) for v in element.get(attribute).split()]
            except ValueError:
                values = []
            if len(values) != 3 or not all(math.isfinite(v) for v in values):
                raise ValueError(
                    f"joint {name!r}: {tag} {attribute} must be 3 finite numbers, got {element.get(attribute)!r}"
                )
            if tag == "axis" and joint.get("type") != "fixed" and not any(values):
                raise ValueError(f"joint {name!r}: axis must not be zero")
    for link in links:  # a loop leaves no root above its links
        seen, k = {link}, link
        while k in parent_of:
            k = parent_of[k]
            if k in seen:
                raise ValueError(f"the joints form a loop through link {k!r}")
            seen.add(k)
    if not parent_of:
        raise ValueError("no joint: not an arm the planner can move")


def _ignore(message: str) -> None:
    pass


@functools.lru_cache(maxsize=8)
def _read_tree(urdf: str) -> tuple[tuple[_Frame, ...], Chain]:
    """Frames in topological order and the chain, parsed once per file."""
    import logging

    import pytorch_kinematics as pk
    from pytorch_kinematics.urdf_parser_py.xml_reflection import core

    logging.getLogger("pytorch_kinematics").setLevel(logging.ERROR)
    # The parser writes a line to stderr per URDF tag it does not know. Its hook is replaced rather than
    # stdout and stderr silenced: a redirect is process-wide, and it swallowed another thread's output (the
    # app's "showing" line, while a warm-up thread parsed the Panda).
    core.on_error = _ignore
    try:
        data = Path(urdf).read_bytes()
    except OSError as e:
        raise FileNotFoundError(f"{urdf}: cannot read robot URDF ({e.strerror or e})") from None
    try:
        text, continuous = _kinematics_only(data)
    except ValueError as e:
        raise ValueError(f"{urdf}: {e}") from None
    try:
        chain = pk.build_chain_from_urdf(text).to(dtype=torch.float64)
    except Exception as e:  # the parser's own errors have no common base
        raise ValueError(f"{urdf}: cannot read the URDF's kinematic tree ({type(e).__name__}: {e})") from None
    if continuous:
        raise ValueError(
            f"{urdf}: continuous joint(s) {', '.join(map(repr, continuous))}: the planner needs a finite range "
            "for every joint (make it revolute, with <limit lower=... upper=...>)"
        )
    frames: list[_Frame] = []
    joints: list[tuple[str, tuple[float, float], int]] = []  # name, limits, frame index
    fingers: list[str] = []

    def visit(frame, parent: int) -> None:
        joint = frame.joint
        origin = torch.eye(4, dtype=torch.float64) if joint.offset is None else joint.offset.get_matrix()[0]
        kind = joint.joint_type
        arm_index = -1
        if kind == "revolute":
            limits = tuple(float(v) for v in joint.limits) if joint.limits is not None else (-np.inf, np.inf)
            if not all(np.isfinite(limits)):
                raise ValueError(f"{urdf}: joint {joint.name!r} has no finite range (limits {limits})")
            if limits[0] >= limits[1]:
                raise ValueError(
                    f"{urdf}: joint {joint.name!r}: lower limit {limits[0]} is not below upper {limits[1]}"
                )
            arm_index = len(joints)
            joints.append((joint.name, limits, len(frames)))
        elif kind == "prismatic":
            fingers.append(joint.name)
        axis = tuple(float(a) for a in joint.axis) if kind != "fixed" else (0.0, 0.0, 1.0)
        frames.append(
            _Frame(frame.name, parent, tuple(map(tuple, origin.tolist())), kind, axis, arm_index, kind == "prismatic")
        )
        index = len(frames) - 1
        for child in frame.children:
            visit(child, index)

    visit(chain._root, -1)
    if not joints:
        raise ValueError(f"{urdf}: no revolute joint: not an arm the planner can move")
    for (before, _, a), (name, _, b) in zip(joints, joints[1:]):
        k = b
        while k >= 0 and k != a:
            k = frames[k].parent
        if k != a:
            raise ValueError(f"{urdf}: joints {before!r} and {name!r} are on two branches: not a serial arm")
    k = joints[-1][2]
    while k >= 0:  # a prismatic joint that moves the arm is not a finger held at an opening
        if frames[k].kind == "prismatic":
            raise ValueError(f"{urdf}: prismatic joint above {frames[k].name!r} moves the arm: not supported")
        k = frames[k].parent
    chain_of = Chain(
        joints=tuple(name for name, _, _ in joints),
        limits=tuple(limits for _, limits, _ in joints),
        tool_link=_tool_link(frames, joints[-1][2]),
        fingers=tuple(fingers),
    )
    return tuple(frames), chain_of


def _fixed_links(frames: tuple[_Frame, ...]) -> set[str]:
    """Links that no arm joint moves: the root and what is rigidly fixed to it."""
    fixed: set[int] = set()
    for k, f in enumerate(frames):  # parents come first
        if f.arm_index < 0 and not f.mimic_finger and (f.parent < 0 or f.parent in fixed):
            fixed.add(k)
    return {frames[k].name for k in fixed}


@dataclass
class _SphereSet:
    """Spheres as parallel lists: frame index, centre in that frame, radius, broad-phase cluster label."""

    frame: list[int]
    center: list[list[float]]
    radius: list[float]
    cluster: list[int]

    def add(self, frame: int, centers: list[list[float]], radius: list[float], cluster: list[int]) -> None:
        self.frame += [frame] * len(centers)
        self.center += centers
        self.radius += radius
        self.cluster += cluster


def _finite(value) -> float:
    """A sphere file's number: a JSON number (not a string or a boolean) that is finite."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{value!r} is not a finite number")
    return float(value)


def _load_spheres(path: Path, names: list[str], fixed: set[str]) -> tuple[_SphereSet, _SphereSet, bool]:
    """The obstacle and self spheres of a sphere file (:mod:`gpd_viz.sphere_fit`), cluster labels unique
    across links, and whether the two sets are the same spheres. Links in ``fixed`` (not moved by any joint)
    get no obstacle spheres: their contacts are those of every configuration, the start's included, which
    pybullet checks."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise ValueError(f"{path}: cannot read the sphere file ({e})") from None
    sets = []
    for key in ("obstacle_spheres", "self_spheres"):
        links = data.get(key) if isinstance(data, dict) else None
        if not isinstance(links, dict) or not links:
            raise ValueError(f"{path}: field {key!r} must map link names to lists of spheres")
        out = _SphereSet([], [], [], [])
        for link, spheres in links.items():
            if link not in names:
                raise ValueError(f"{path}: {key} names link {link!r}, which this URDF lacks")
            if key == "obstacle_spheres" and link in fixed:
                continue
            try:
                centers = [[_finite(v) for v in sp["center"]] for sp in spheres]
                radii = [_finite(sp["radius"]) for sp in spheres]
                labels = [int(sp.get("cluster", 0)) for sp in spheres]
            except (KeyError, TypeError, ValueError, OverflowError) as e:
                raise ValueError(
                    f"{path}: {key}[{link!r}]: each sphere needs a center [x, y, z] and a radius, finite numbers ({e})"
                ) from None
            if any(len(c) != 3 for c in centers) or any(not r > 0 for r in radii):
                raise ValueError(f"{path}: {key}[{link!r}]: a centre is not 3 numbers or a radius is not positive")
            base = max(out.cluster, default=-1) + 1
            out.add(names.index(link), centers, radii, [base + k for k in labels])
        sets.append(out)
    obstacle, self_set = sets
    if not obstacle.radius:
        raise ValueError(f"{path}: obstacle_spheres: no sphere on a link that a joint moves")
    moving_self = [
        (f, c, r) for f, c, r in zip(self_set.frame, self_set.center, self_set.radius) if names[f] not in fixed
    ]
    return obstacle, self_set, list(zip(obstacle.frame, obstacle.center, obstacle.radius)) == moving_self


def box_spheres(box: Box) -> tuple[list[list[float]], float]:
    """Equal spheres covering a box: a grid of near-cubic cells, each inside its cell's circumsphere.

    Returns the centres (in the frame the box's pose is given in) and the radius.
    """
    size = torch.tensor(box.size, dtype=torch.float64)
    cells = torch.ceil(size / size.min() - 1e-9).long()  # cells per axis: the shortest edge sets the cell
    axes = [((torch.arange(int(n), dtype=torch.float64) + 0.5) / n - 0.5) * s for n, s in zip(cells, size)]
    local = torch.cartesian_prod(*axes).reshape(-1, 3)
    rotation = quaternion_xyzw_to_matrix(torch.tensor(box.quaternion_xyzw, dtype=torch.float64))
    centers = local @ rotation.T + torch.tensor(box.position, dtype=torch.float64)
    return centers.tolist(), float((size / cells).norm() / 2)


class Robot:
    """A serial arm (the Panda unless ``urdf`` names another) with a fixed finger opening, on one device and
    dtype.

    Joint batches are ``(..., D)`` in the order of :attr:`joint_names` (the URDF's revolute joints from the
    root to the tool: ``panda_joint1..7``), radians; :attr:`tool_link` is the link after the last joint and
    the fixed joints below it (``panda_hand``). ``spheres`` names the sphere file
    (:mod:`gpd_viz.sphere_fit`); without it, ``$GPD_VIZ_SPHERES`` or the shipped ``SPHERES_FILE``.
    """

    def __init__(
        self,
        urdf: str | Path | None = None,
        finger_opening: float = DEFAULT_FINGER_OPENING,
        *,
        device: torch.device | str | None = None,
        dtype: torch.dtype = torch.float32,
        attached: tuple[Attached, ...] = (),
        spheres: str | Path | None = None,
        tool_link: str | None = None,
        ready: tuple[float, ...] | None = None,
    ):
        self.urdf = Path(urdf) if urdf is not None else panda_urdf_path()
        self.spheres_file = Path(spheres or os.environ.get(SPHERES_ENV) or SPHERES_FILE)
        self.finger_opening = float(finger_opening)
        self.device, self.dtype = torch.device(device or "cpu"), dtype
        frames, chain = _read_tree(str(self.urdf))
        self.chain = _with_tool(frames, chain, str(self.urdf), tool_link)
        self._tool_override = tool_link
        if ready is not None and len(ready) != self.chain.dof:
            raise ValueError(f"ready: {len(ready)} values for {self.chain.dof} joints")
        self._ready = None if ready is None else tuple(float(v) for v in ready)
        # A held object with no link named is held by the tool.
        self.attached = tuple(a if a.link is not None else replace(a, link=self.tool_link) for a in attached)
        self._frames = frames
        self.link_names: list[str] = [f.name for f in frames]
        self.kernel_robot = self._describe(frames, self.chain.limits)
        kr, opts = self.kernel_robot, dict(dtype=dtype, device=self.device)
        self.lower = torch.tensor(kr.lower, **opts)  # (D,)
        self.upper = torch.tensor(kr.upper, **opts)  # (D,)
        self.sphere_link = torch.tensor(kr.sphere_frame, dtype=torch.long, device=self.device)  # (S,)
        self.sphere_local = torch.tensor(kr.sphere_center, **opts)  # (S, 3) in the link frame
        self.sphere_radii = torch.tensor(kr.sphere_radius, **opts)  # (S,)
        # Spheres 0..obstacle_spheres - 1 meet obstacles; spheres self_first.. meet each other.
        self.obstacle_spheres, self.obstacle_groups = kr.obstacle_spheres, kr.obstacle_groups
        self.self_first = kr.self_first  # spheres self_first.. form the self pairs
        # Spheres in runs of one link: one (3, 3) x (3, k) product per run instead of a gather.
        starts = [0] + [k for k in range(1, len(kr.sphere_frame)) if kr.sphere_frame[k] != kr.sphere_frame[k - 1]]
        ends = starts[1:] + [len(kr.sphere_frame)]
        self._sphere_groups = [
            (int(kr.sphere_frame[a]), self.sphere_local[a:b].T.contiguous()) for a, b in zip(starts, ends)
        ]
        # Broad phases bound each cluster of spheres by its anchor sphere (KernelRobot): anchors (A,),
        # sphere_group (S,), sphere_reach (S,), and anchor_bound (A,), the radius of a ball around each anchor
        # that holds its cluster.
        self.anchors = torch.tensor(kr.anchors, device=self.device)
        self.sphere_group = torch.tensor(kr.sphere_group, device=self.device)
        self.sphere_reach = torch.tensor(kr.sphere_reach, **opts)
        self.anchor_bound = torch.tensor(kr.anchor_bound, **opts)
        eye = np.eye(3)
        self._steps = [  # per frame: parent, joint, rotation, position, basis_t (None for the identity)
            (
                int(kr.parent[f]),
                int(kr.joint[f]),
                torch.tensor(kr.rotation[f], **opts),
                torch.tensor(kr.origin_position[f], **opts),
                None if np.array_equal(kr.basis_t[f], eye) else torch.tensor(kr.basis_t[f], **opts),
            )
            for f in range(len(frames))
        ]

    def _describe(self, frames: tuple[_Frame, ...], limits: tuple[tuple[float, float], ...]) -> KernelRobot:
        """The arm with its finger opening and held objects as a :class:`KernelRobot`, its values rounded to
        this robot's dtype: the kernel (float64) and the eager code (this dtype) then see the same robot."""
        fixed = _fixed_links(frames)
        obstacle, self_set, shared = _load_spheres(self.spheres_file, self.link_names, fixed)
        if shared:  # one set: the self pairs use the obstacle spheres and the fixed links' own
            keep = [k for k, f in enumerate(self_set.frame) if self.link_names[f] in fixed]
            self_set = _SphereSet(
                *([getattr(self_set, n)[k] for k in keep] for n in ("frame", "center", "radius", "cluster"))
            )
        for a in self.attached:  # held objects are more spheres of the holding link, in both sets
            if a.link not in self.link_names:
                raise ValueError(f"attached object {a.box.name!r}: unknown link {a.link!r}")
            link = self.link_names.index(a.link)
            box_centers, box_radius = box_spheres(a.box)
            radii = [box_radius] * len(box_centers)
            obstacle.add(link, box_centers, radii, [max(obstacle.cluster) + 1] * len(box_centers))
            if not shared:
                own = [c for f, c in zip(self_set.frame, self_set.cluster) if f == link]  # joins its link's group
                label = own[0] if own else max(self_set.cluster, default=-1) + 1
                self_set.add(link, box_centers, radii, [label] * len(box_centers))
        # Obstacle spheres first, then self spheres (with one set: only the fixed links'), each in runs of one
        # cluster (so of one link): :meth:`spheres` computes them run by run.
        offset = max(obstacle.cluster) + 1
        order = [("o", k) for k in sorted(range(len(obstacle.frame)), key=lambda k: obstacle.cluster[k])]
        order += [("s", k) for k in sorted(range(len(self_set.frame)), key=lambda k: self_set.cluster[k])]

        def pick(field: str) -> list:
            return [getattr(obstacle if which == "o" else self_set, field)[k] for which, k in order]

        cluster = [obstacle.cluster[k] if which == "o" else offset + self_set.cluster[k] for which, k in order]
        origins = np.array([f.origin for f in frames], dtype=np.float64)  # (F, 4, 4)
        axes = np.array([f.axis for f in frames], dtype=np.float64)
        rotations, positions = origins[:, :3, :3], origins[:, :3, 3]
        for k, f in enumerate(frames):
            if f.mimic_finger:  # the finger joint is held at the set opening: a fixed frame
                positions[k] = positions[k] + rotations[k] @ (self.finger_opening * axes[k])

        def rounded(values) -> np.ndarray:
            return torch.tensor(np.asarray(values, dtype=np.float64)).to(self.dtype).double().numpy()

        return KernelRobot(
            parent=[f.parent for f in frames],
            joint=[f.arm_index for f in frames],
            origin_rotation=rounded(rotations),
            origin_position=rounded(positions),
            axis=axes,
            lower=rounded([lo for lo, _ in limits]),
            upper=rounded([hi for _, hi in limits]),
            sphere_frame=pick("frame"),
            sphere_center=rounded(pick("center")),
            sphere_radius=rounded(pick("radius")),
            sphere_cluster=cluster,
            obstacle_spheres=len(obstacle.frame),
            self_first=0 if shared else len(obstacle.frame),
        )

    @classmethod
    def of(
        cls, setup: RobotSetup, *, device: torch.device | str | None = None, dtype: torch.dtype = torch.float32
    ) -> Robot:
        """The robot a scene describes (its ``robot`` field), on ``device`` in ``dtype``."""
        return cls(
            setup.urdf,
            setup.finger_opening,
            device=device,
            dtype=dtype,
            attached=setup.attached,
            spheres=setup.spheres,
            tool_link=setup.tool_link,
            ready=setup.ready,
        )

    @property
    def setup(self) -> RobotSetup:
        """What :meth:`of` builds this robot from (on another device or dtype: ``Robot.of(robot.setup, ...)``)."""
        return RobotSetup(
            str(self.urdf),
            self.finger_opening,
            self.attached,
            str(self.spheres_file),
            self._tool_override,
            ready=self._ready,
        )

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.chain.joints

    @property
    def ready(self) -> tuple[float, ...]:
        """A neutral pose to seed IK and data from: the one given (a prepared robot's card), else the Panda's
        :data:`READY`, else the middle of each joint's range."""
        if self._ready is not None:
            return self._ready
        if self.joint_names == ARM_JOINTS:
            return READY
        return tuple(float(lo + hi) / 2 for lo, hi in self.chain.limits)

    @property
    def dof(self) -> int:
        return self.chain.dof

    @property
    def tool_link(self) -> str:
        return self.chain.tool_link

    # ------------------------------------------------------------------ limits

    def within_limits(self, q: torch.Tensor, tol: float = 0.0) -> torch.Tensor:
        """(..., D) -> (...) bool: every joint within [lower - tol, upper + tol]."""
        return ((q >= self.lower - tol) & (q <= self.upper + tol)).all(-1)

    def clamp(self, q: torch.Tensor) -> torch.Tensor:
        return torch.maximum(torch.minimum(q, self.upper), self.lower)

    @property
    def link_parents(self) -> list[int]:
        """Each link's parent as an index into ``link_names``; -1 for the root."""
        return [f.parent for f in self._frames]

    def link_index(self, name: str) -> int:
        try:
            return self.link_names.index(name)
        except ValueError:
            raise ValueError(f"unknown link {name!r}; links: {', '.join(self.link_names)}") from None

    # ------------------------------------------------------------------ kinematics

    def _forward(self, q: torch.Tensor) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """(N, D) -> per frame (R (N, 3, 3), p (N, 3)) in the world frame (compiled twin:
        :func:`gpd_viz.kernel.fk.forward`)."""
        out: list[tuple[torch.Tensor, torch.Tensor]] = []
        n = q.shape[0]
        cos, sin = torch.cos(q)[:, :, None], torch.sin(q)[:, :, None]  # (N, D, 1)
        for parent, joint, rot, pos, basis_t in self._steps:
            if parent < 0:
                out.append((rot.expand(n, 3, 3), pos.expand(n, 3)))
                continue
            r_parent, p_parent = out[parent]
            p = p_parent + r_parent @ pos
            r = r_parent @ rot
            if joint >= 0:
                c, s = cos[:, joint], sin[:, joint]
                r = torch.stack([c * r[..., 0] + s * r[..., 1], c * r[..., 1] - s * r[..., 0], r[..., 2]], dim=-1)
                if basis_t is not None:
                    r = r @ basis_t
            out.append((r, p))
        return out

    def _flat(self, q: torch.Tensor) -> torch.Tensor:
        if q.shape[-1] != self.dof:
            raise ValueError(f"expected joint batches of shape (..., {self.dof}), got {tuple(q.shape)}")
        return q.reshape(-1, self.dof).to(device=self.device, dtype=self.dtype)

    def link_transforms(self, q: torch.Tensor) -> torch.Tensor:
        """World transforms of all links: (..., D) -> (..., L, 4, 4), in ``link_names`` order."""
        frames = self._forward(self._flat(q))
        r = torch.stack([f[0] for f in frames], dim=1)  # (N, L, 3, 3)
        p = torch.stack([f[1] for f in frames], dim=1)  # (N, L, 3)
        bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=self.dtype, device=self.device).expand(*r.shape[:2], 1, 4)
        t = torch.cat([torch.cat([r, p[..., None]], dim=-1), bottom], dim=-2)
        return t.reshape(*q.shape[:-1], len(frames), 4, 4)

    def link_pose(self, q: torch.Tensor, link: str | None = None) -> torch.Tensor:
        """(..., D) -> (..., 4, 4) world transform of one link (default: the tool link)."""
        # A copy, not a view: a view would keep every link's transforms alive as long as this one link's.
        return self.link_transforms(q)[..., self.link_index(link or self.tool_link), :, :].clone()

    def held_poses(self, q: torch.Tensor) -> torch.Tensor:
        """World poses of the held boxes: (..., D) -> (..., A, 4, 4), in ``attached`` order.

        Each is its link's pose times the box's pose in that link's frame.
        """
        links = self.link_transforms(q)
        poses = [links[..., self.link_names.index(a.link), :, :] @ self._box_frame(a) for a in self.attached]
        return torch.stack(poses, dim=-3) if poses else links[..., :0, :, :]

    def _box_frame(self, attached: Attached) -> torch.Tensor:
        local = torch.eye(4, dtype=self.dtype, device=self.device)
        local[:3, :3] = quaternion_xyzw_to_matrix(
            torch.tensor(attached.box.quaternion_xyzw, dtype=self.dtype, device=self.device)
        )
        local[:3, 3] = torch.tensor(attached.box.position, dtype=self.dtype, device=self.device)
        return local

    def spheres(self, q: torch.Tensor) -> torch.Tensor:
        """World centres of the collision spheres: (..., D) -> (..., S, 3); radii in ``sphere_radii``."""
        frames = self._forward(self._flat(q))
        centers = torch.cat(
            [frames[i][0] @ local + frames[i][1][..., None] for i, local in self._sphere_groups], dim=-1
        )
        return centers.transpose(-1, -2).reshape(*q.shape[:-1], -1, 3)

    def jacobian(self, q: torch.Tensor, link: str | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Geometric Jacobian of ``link`` (default: the tool link): (..., D) -> (pose (..., 4, 4), J (..., 6, D)),
        rows (v, w).

        For revolute joint i with world axis z_i through p_i: J_i = [z_i x (p - p_i); z_i].
        """
        t = self.link_transforms(q)
        pose = t[..., self.link_index(link or self.tool_link), :, :]
        points, axes = self._joint_axes(t)
        linear = torch.linalg.cross(axes, pose[..., None, :3, 3] - points, dim=-1)  # (..., D, 3)
        return pose, torch.cat([linear, axes], dim=-1).transpose(-1, -2)

    def joint_axes(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(..., D) -> (points (..., D, 3), unit axes (..., D, 3)): each arm joint's axis in the world."""
        return self._joint_axes(self.link_transforms(q))

    def _joint_axes(self, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        index = sorted(
            (k for k, f in enumerate(self._frames) if f.arm_index >= 0), key=lambda k: self._frames[k].arm_index
        )
        local = torch.tensor([self._frames[k].axis for k in index], dtype=self.dtype, device=self.device)
        frames = t[..., index, :, :]
        return frames[..., :3, 3], (frames[..., :3, :3] @ local[..., None])[..., 0]


def scene_robot(scene: Scene, *, device: torch.device | str | None = None, dtype: torch.dtype = torch.float32) -> Robot:
    """The robot of ``scene``, checked against the scene: SceneError, naming the field, for a URDF, tool link,
    held object's link, goal link or sphere file the planner cannot use, and for joint vectors whose length
    is not the robot's joint count. Robots are built once per set-up, device and dtype, and shared."""
    setup = scene.robot
    urdf = str(setup.urdf or panda_urdf_path())

    def fail(field: str, problem: str) -> SceneError:
        return SceneError(scene.source, field, problem)

    try:
        frames, chain = _read_tree(urdf)
    except (OSError, ValueError) as e:
        raise fail("robot.urdf", str(e)) from None
    try:
        chain = _with_tool(frames, chain, urdf, setup.tool_link)
    except ValueError as e:
        raise fail("robot.tool_link", str(e)) from None
    links = [f.name for f in frames]
    for i, a in enumerate(setup.attached):
        if a.link is not None and a.link not in links:
            raise fail(f"robot.attached[{i}].link", f"no link {a.link!r} in {urdf}; links: {', '.join(links)}")
    vectors = [("start", scene.start)]
    if isinstance(scene.goal, JointGoal):
        vectors.append(("goal.joints", scene.goal.joints))
    else:
        vectors += [(f"goal.candidates[{i}]", c) for i, c in enumerate(scene.goal.candidates)]
        if scene.goal.link is not None and scene.goal.link not in links:
            raise fail("goal.link", f"no link {scene.goal.link!r} in {urdf}; links: {', '.join(links)}")
    for field, joints in vectors:
        if len(joints) != chain.dof:
            raise fail(
                field, f"has {len(joints)} joint values, but the robot has {chain.dof}: {', '.join(chain.joints)}"
            )
    try:
        return _shared(setup, str(torch.device(device or "cpu")), dtype)
    except ValueError as e:
        hint = ""
        if setup.spheres is None and setup.urdf is not None:
            hint = " (this robot needs a sphere file of its own: python -m gpd_viz.sphere_fit URDF --out FILE)"
        raise fail("robot.spheres", f"{e}{hint}") from None


@functools.lru_cache(maxsize=8)
def _shared(setup: RobotSetup, device: str, dtype: torch.dtype) -> Robot:
    return Robot.of(setup, device=device, dtype=dtype)


def robot_record(setup: RobotSetup) -> dict:
    """The robot a data set or prior is for: its URDF (one of pybullet_data's as ``pybullet_data:PATH``, so that
    the record reads alike on every machine) and its joints in order."""
    from .robot_card import urdf_reference

    if setup.urdf is None:
        return dict(PANDA_RECORD)
    reference = urdf_reference(Path(setup.urdf), Path(setup.card or Path(setup.urdf).parent))
    return {"urdf": reference, "joints": list(read_chain(setup.urdf).joints)}
