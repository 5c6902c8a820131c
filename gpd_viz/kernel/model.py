"""What the compiled kernel knows of a robot and of a checker: frozen records of flat float64 / int64 arrays.

:class:`KernelRobot` is a robot: a tree of frames, each a fixed transform from its parent followed by a
rotation about its own joint axis (revolute joints; fixed frames have none), the joint limits, and the
collision spheres fixed to the frames. :class:`gpd_viz.robot.Robot` builds one from a URDF and takes its
own broad-phase arrays from it; another robot supplies its own. :class:`KernelChecker` is what a
:class:`gpd_viz.collision.SphereChecker` adds for one scene: the obstacles, the self-collision sphere pairs
and the pinned ends' allowances. Both check their arrays on construction, naming the field that is wrong.

Numba cannot read dataclasses, so each record hands the kernel its arrays as a named tuple
(:meth:`KernelRobot.arrays`, :meth:`KernelChecker.arrays`), the fields in the same order and by the same names.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass, field, fields

import numpy as np

BOX, CYLINDER, SPHERE = 0, 1, 2  # KernelChecker.obstacle_kind
_ORTHONORMAL_TOL = 1e-6


def _checked(record, spec: dict[str, tuple[type, str]]) -> dict[str, int]:
    """Replace each field named in ``spec`` by a C-contiguous array of its dtype and check its shape.

    A shape is a string of dimensions, each a number or a letter; fields sharing a letter share that size.
    Returns the size of each letter.
    """
    owner, sizes = type(record).__name__, {}
    for name, (dtype, dims) in spec.items():
        value = np.asarray(getattr(record, name))
        if dtype is np.int64 and value.size and value.dtype.kind not in "iub":
            raise ValueError(f"{owner}.{name}: must hold integers, got {value.dtype}")
        value = np.ascontiguousarray(value, dtype=dtype)
        want = dims.split()
        if value.ndim != len(want):
            raise ValueError(f"{owner}.{name}: expected shape ({', '.join(want)}), got {value.shape}")
        for dim, size in zip(want, value.shape):
            expected = int(dim) if dim.isdigit() else sizes.setdefault(dim, size)
            if size != expected:
                known = ", ".join(f"{k} = {v}" for k, v in sizes.items())
                raise ValueError(f"{owner}.{name}: expected shape ({', '.join(want)}) with {known}, got {value.shape}")
        if dtype is np.float64 and not np.isfinite(value).all():
            raise ValueError(f"{owner}.{name}: has a non-finite value")
        object.__setattr__(record, name, value)
    return sizes


def _fold_axes(origin_rotation: np.ndarray, axis: np.ndarray, joint: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, 3, 3) rotations R and bases P^T such that a frame's rotation by q about its axis is R Rz(q) P^T.

    With P an orthonormal basis whose z is the axis, Rot(axis, q) = P Rz(q) P^T, so the origin's rotation
    O and P fold into R = O P: a joint then only mixes two columns. P is the identity for z axes and
    fixed frames.
    """
    rotation, basis_t = origin_rotation.copy(), np.broadcast_to(np.eye(3), origin_rotation.shape).copy()
    for f in np.flatnonzero(joint >= 0):
        z = axis[f]
        if np.allclose(z, (0.0, 0.0, 1.0)):
            continue
        x = np.cross((1.0, 0.0, 0.0) if abs(z[0]) < 0.9 else (0.0, 1.0, 0.0), z)
        x /= np.linalg.norm(x)
        basis = np.stack([x, np.cross(z, x), z], axis=1)
        rotation[f], basis_t[f] = origin_rotation[f] @ basis, basis.T
    return rotation, basis_t


def _anchor_spheres(cluster: np.ndarray, center: np.ndarray, radius: np.ndarray) -> tuple[np.ndarray, ...]:
    """One anchor sphere per cluster, for broad phases: the one whose ball holding its cluster's spheres is
    smallest.

    A cluster is rigid (its spheres share a frame), so each sphere's centre stays
    ``reach_s = |c_s - c_anchor|`` from its anchor's in every configuration, and for any 1-Lipschitz
    distance field sd(x_s) >= sd(x_anchor) - reach_s.
    Returns anchors (A,), each sphere's group (S,) in 0..A-1 (clusters in ascending label order), and reach (S,).
    """
    offsets = np.linalg.norm(center[:, None] - center[None], axis=-1)  # (S, S)
    worst = np.where(cluster[:, None] == cluster[None], offsets + radius, 0.0).max(1)  # as anchor: farthest surface
    labels = np.unique(cluster)
    anchors = np.array([np.argmin(np.where(cluster == k, worst, np.inf)) for k in labels], dtype=np.int64)
    group = np.searchsorted(labels, cluster)
    return anchors, group, offsets[np.arange(len(cluster)), anchors[group]]


def _group_leads(
    frame: np.ndarray, center: np.ndarray, radius: np.ndarray, anchors: np.ndarray, group: np.ndarray, obstacle: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per group, the lead group of its frame among the obstacle groups (the one whose anchor's ball holding
    all the frame's obstacle spheres is smallest) and the distance between the two anchors."""
    lead = np.arange(len(anchors), dtype=np.int64)
    offset = np.zeros(len(anchors))
    for f in np.unique(frame[:obstacle]):
        members = np.flatnonzero(frame[:obstacle] == f)
        groups = np.unique(group[members])
        worst = [(np.linalg.norm(center[members] - center[anchors[g]], axis=1) + radius[members]).max() for g in groups]
        best = groups[int(np.argmin(worst))]
        lead[groups] = best
        offset[groups] = np.linalg.norm(center[anchors[groups]] - center[anchors[best]], axis=1)
    return lead, offset


@dataclass(frozen=True, eq=False)
class KernelRobot:
    """A robot for the kernel: F frames, J joints and S collision spheres.

    Frames are in topological order: frame 0 is the root and every other frame's parent comes before it.
    Frame f's world pose is its parent's times ``(origin_rotation[f], origin_position[f])``, then, for a
    joint frame, a rotation by ``q[joint[f]]`` about ``axis[f]`` (in frame f's coordinates).
    """

    parent: np.ndarray  # (F,) the parent frame, -1 for the root
    joint: np.ndarray  # (F,) the joint 0..J-1 that turns the frame, -1 for a fixed frame; each joint once
    origin_rotation: np.ndarray  # (F, 3, 3) the frame's fixed rotation in its parent frame
    origin_position: np.ndarray  # (F, 3) metres, in the parent frame
    axis: np.ndarray  # (F, 3) unit joint axis in the frame's own coordinates (any unit vector for fixed frames)
    lower: np.ndarray  # (J,) rad
    upper: np.ndarray  # (J,)
    sphere_frame: np.ndarray  # (S,) the frame each collision sphere is fixed to
    sphere_center: np.ndarray  # (S, 3) metres, in that frame
    sphere_radius: np.ndarray  # (S,)
    # Broad-phase groups: spheres with one label share a frame. The first ``obstacle_spheres`` spheres meet
    # obstacles; spheres ``self_first``.. form the self-collision pairs (0 when both use one set, else a coarse
    # set after the obstacle spheres). The obstacle spheres' labels are below the others', so their groups
    # come first.
    sphere_cluster: np.ndarray  # (S,)
    obstacle_spheres: int
    self_first: int
    # Derived on construction. Forward kinematics: world = parent @ rotation @ Rz(q) @ basis_t (see _fold_axes).
    rotation: np.ndarray = field(init=False)  # (F, 3, 3)
    basis_t: np.ndarray = field(init=False)  # (F, 3, 3)
    # Broad phases bound each frame's spheres by one anchor sphere (see _anchor_spheres).
    anchors: np.ndarray = field(init=False)  # (A,) sphere indices, one per cluster
    sphere_group: np.ndarray = field(init=False)  # (S,) each sphere's anchor group 0..A-1
    sphere_reach: np.ndarray = field(init=False)  # (S,) distance from each sphere's centre to its anchor's
    anchor_bound: np.ndarray = field(init=False)  # (A,) radius of a ball around the anchor holding the group
    anchor_reach: np.ndarray = field(init=False)  # (A,) the group's largest sphere_reach
    group_start: np.ndarray = field(init=False)  # (A + 1,) group a is group_spheres[group_start[a]:group_start[a + 1]]
    group_spheres: np.ndarray = field(init=False)  # (S,)
    obstacle_groups: int = field(init=False)  # groups 0..obstacle_groups - 1 hold the obstacle spheres
    # A second broad-phase level: per frame, one obstacle group leads; the others' anchor distances are bounded
    # by the lead's less their anchors' fixed offset, and computed exactly only where that bound is near.
    group_lead: np.ndarray = field(init=False)  # (A,) the lead group of each group's frame (itself for leads)
    group_offset: np.ndarray = field(init=False)  # (A,) metres from the group's anchor to its lead's

    def __post_init__(self) -> None:
        i, f = np.int64, np.float64
        sizes = _checked(
            self,
            {
                "parent": (i, "F"),
                "joint": (i, "F"),
                "origin_rotation": (f, "F 3 3"),
                "origin_position": (f, "F 3"),
                "axis": (f, "F 3"),
                "lower": (f, "J"),
                "upper": (f, "J"),
                "sphere_frame": (i, "S"),
                "sphere_center": (f, "S 3"),
                "sphere_radius": (f, "S"),
                "sphere_cluster": (i, "S"),
            },
        )
        frames, joints = sizes["F"], sizes["J"]
        if frames == 0 or self.parent[0] != -1:
            raise ValueError("KernelRobot.parent: frame 0 must be the root (parent -1)")
        late = [k for k in range(1, frames) if not 0 <= self.parent[k] < k]
        if late:
            raise ValueError(
                f"KernelRobot.parent: frame {late[0]}'s parent {self.parent[late[0]]} does not come before it"
            )
        moved = self.joint[self.joint >= 0]
        if (self.joint < -1).any() or sorted(moved.tolist()) != list(range(joints)):
            raise ValueError(f"KernelRobot.joint: must name each of the {joints} joints once (or -1), got {self.joint}")
        rotations = self.origin_rotation
        if np.abs(rotations @ rotations.transpose(0, 2, 1) - np.eye(3)).max(initial=0.0) > _ORTHONORMAL_TOL:
            raise ValueError("KernelRobot.origin_rotation: not every rotation is orthonormal")
        if np.abs(np.linalg.norm(self.axis[self.joint >= 0], axis=-1) - 1).max(initial=0.0) > _ORTHONORMAL_TOL:
            raise ValueError("KernelRobot.axis: a joint axis is not a unit vector")
        if (self.lower > self.upper).any():
            raise ValueError(f"KernelRobot.lower: above upper for joint(s) {np.flatnonzero(self.lower > self.upper)}")
        if sizes["S"] == 0 or not ((0 <= self.sphere_frame) & (self.sphere_frame < frames)).all():
            raise ValueError(f"KernelRobot.sphere_frame: needs at least one sphere, each on a frame 0..{frames - 1}")
        if (self.sphere_radius <= 0).any():
            raise ValueError("KernelRobot.sphere_radius: radii must be positive")
        obstacle = int(self.obstacle_spheres)
        if not 0 < obstacle <= sizes["S"]:
            raise ValueError(f"KernelRobot.obstacle_spheres: must be within 1..{sizes['S']}, got {obstacle}")
        if not 0 <= int(self.self_first) <= obstacle:
            raise ValueError(f"KernelRobot.self_first: must be within 0..{obstacle}, got {self.self_first}")
        object.__setattr__(self, "self_first", int(self.self_first))
        cluster = self.sphere_cluster
        for label in np.unique(cluster):
            if len(np.unique(self.sphere_frame[cluster == label])) > 1:
                raise ValueError(f"KernelRobot.sphere_cluster: cluster {label} spans more than one frame")
        if obstacle < sizes["S"] and cluster[:obstacle].max() >= cluster[obstacle:].min():
            raise ValueError("KernelRobot.sphere_cluster: the obstacle spheres' labels must be below the others'")
        rotation, basis_t = _fold_axes(self.origin_rotation, self.axis, self.joint)
        anchors, group, reach = _anchor_spheres(cluster, self.sphere_center, self.sphere_radius)
        bound, longest = np.zeros(len(anchors)), np.zeros(len(anchors))
        np.maximum.at(bound, group, reach + self.sphere_radius)
        np.maximum.at(longest, group, reach)
        derived = {
            "rotation": rotation,
            "basis_t": basis_t,
            "anchors": anchors,
            "sphere_group": group.astype(np.int64),
            "sphere_reach": reach,
            "anchor_bound": bound,
            "anchor_reach": longest,
            "group_start": np.concatenate([[0], np.bincount(group, minlength=len(anchors)).cumsum()]).astype(np.int64),
            "group_spheres": np.argsort(group, kind="stable").astype(np.int64),
        }
        object.__setattr__(self, "obstacle_spheres", obstacle)
        object.__setattr__(self, "obstacle_groups", int(group[:obstacle].max()) + 1)
        lead, offset = _group_leads(self.sphere_frame, self.sphere_center, self.sphere_radius, anchors, group, obstacle)
        object.__setattr__(self, "group_lead", lead)
        object.__setattr__(self, "group_offset", offset)
        for name, value in derived.items():
            object.__setattr__(self, name, np.ascontiguousarray(value))

    @property
    def joints(self) -> int:
        """J, the number of joints."""
        return self.lower.shape[0]

    def arrays(self) -> RobotArrays:
        """The fields as the named tuple the compiled functions take."""
        return RobotArrays(*(getattr(self, f.name) for f in fields(self)))


@dataclass(frozen=True, eq=False)
class KernelChecker:
    """One scene's obstacles and a robot's self-collision pairs, for the kernel: O obstacles, P sphere pairs in
    K runs, one run per pair of anchor groups (``link_pair_*``), for S robot spheres."""

    obstacle_kind: np.ndarray  # (O,) BOX, CYLINDER or SPHERE
    obstacle_center: np.ndarray  # (O, 3)
    obstacle_rotation: np.ndarray  # (O, 3, 3) local axes as columns
    obstacle_size: np.ndarray  # (O, 3): half sizes; (radius, half height, 0); (radius, 0, 0)
    pair_i: np.ndarray  # (P,) sphere pairs checked for self-collision, sorted by the groups they join
    pair_j: np.ndarray  # (P,)
    link_pair_a: np.ndarray  # (K,) the anchor groups of run k
    link_pair_b: np.ndarray  # (K,)
    link_pair_start: np.ndarray  # (K,) run k is pairs link_pair_start[k] .. + link_pair_count[k] - 1
    link_pair_count: np.ndarray  # (K,)
    end_overlap: np.ndarray  # (2, So, O) metres each obstacle sphere may overlap an obstacle at the start, goal

    def __post_init__(self) -> None:
        i, f = np.int64, np.float64
        sizes = _checked(
            self,
            {
                "obstacle_kind": (i, "O"),
                "obstacle_center": (f, "O 3"),
                "obstacle_rotation": (f, "O 3 3"),
                "obstacle_size": (f, "O 3"),
                "pair_i": (i, "P"),
                "pair_j": (i, "P"),
                "link_pair_a": (i, "K"),
                "link_pair_b": (i, "K"),
                "link_pair_start": (i, "K"),
                "link_pair_count": (i, "K"),
                "end_overlap": (f, "2 So O"),
            },
        )
        if not np.isin(self.obstacle_kind, (BOX, CYLINDER, SPHERE)).all():
            raise ValueError(f"KernelChecker.obstacle_kind: must be BOX, CYLINDER or SPHERE, got {self.obstacle_kind}")
        for name in ("pair_i", "pair_j"):
            if (getattr(self, name) < 0).any():
                raise ValueError(f"KernelChecker.{name}: sphere indices must not be negative")
        counts = self.link_pair_count
        if (counts < 0).any() or counts.sum() != sizes["P"] or (self.link_pair_start != counts.cumsum() - counts).any():
            raise ValueError("KernelChecker.link_pair_start: the runs must cover the pairs in order, each once")

    def arrays(self) -> CheckerArrays:
        """The fields as the named tuple the compiled functions take."""
        return CheckerArrays(*(getattr(self, f.name) for f in fields(self)))


RobotArrays = namedtuple("RobotArrays", [f.name for f in fields(KernelRobot)])
CheckerArrays = namedtuple("CheckerArrays", [f.name for f in fields(KernelChecker)])
