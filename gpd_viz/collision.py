"""Collision verdicts: the exact pybullet checker (the one truth) and a fast sphere checker.

:class:`ExactChecker` builds a pybullet DIRECT world from a scene: the Panda from
its URDF with the scene's finger opening and the obstacles as primitive shapes.
A configuration is valid when it is within the joint limits, no link penetrates
an obstacle and no two links that are not joined penetrate each other. A path is
valid when every configuration on it is, sampled densely (max joint step 0.01 rad).

:class:`SphereChecker` is the planner's batched stand-in: robot spheres
(:mod:`gpd_viz.robot`) against the obstacles' exact signed distances
(:mod:`gpd_viz.geometry`). The spheres cover the collision meshes, so it errs on
the safe side: what it calls free is free under pybullet too. The one exception is
the pinned ends' allowance (:meth:`SphereChecker.path_allowance`): where a path's start
or goal, valid under pybullet, overlaps an obstacle by the spheres' excess, that overlap
is forgiven there and for a short stretch after the start and before the goal.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import torch

from ._silence import import_pybullet
from .geometry import Shapes, signed_distance, sphere_signed_distance
from .kernel import BOX, CYLINDER, SPHERE, KernelChecker
from .robot import Robot, scene_robot
from .scene import Attached, Box, Cylinder, Scene, Sphere

MAX_STEP = 0.01  # rad: the densest joint step between checked configurations
LIMIT_TOL = 1e-6  # rad: float rounding allowed at the joint limits
SELF_GAP = 2  # links this many joints apart or more are checked against each other
SELF_OVERLAP = 0.1  # sphere pairs overlapping this often in random configurations are neighbours
BROAD_SLACK = 1e-4  # m: broad phases keep this much extra, for float rounding of the rigid offsets
SELF_PAIR_SAMPLES = 4000  # random configurations that estimate how often two spheres overlap
PIN_FADE = 0.1  # the pinned ends' allowance fades to 0 over this fraction of a path, from either end
PIN_SLACK = 1e-6  # m: added to a non-zero allowance, so that the end itself is clear despite float rounding


class JointInfo(NamedTuple):
    """A row of pybullet's ``getJointInfo``."""

    index: int
    name: bytes
    type: int
    q_index: int
    u_index: int
    flags: int
    damping: float
    friction: float
    lower_limit: float
    upper_limit: float
    max_force: float
    max_velocity: float
    link_name: bytes
    axis: tuple
    parent_frame_position: tuple
    parent_frame_orientation: tuple
    parent_index: int  # -1: the base


class ContactPoint(NamedTuple):
    """A row of pybullet's ``getContactPoints``."""

    flag: int
    body_a: int
    body_b: int
    link_a: int
    link_b: int
    position_on_a: tuple
    position_on_b: tuple
    normal_on_b: tuple
    distance: float  # m: negative for penetration
    normal_force: float
    lateral_friction_1: float
    lateral_friction_direction_1: tuple
    lateral_friction_2: float
    lateral_friction_direction_2: tuple


class HeldBody(NamedTuple):
    """A held object in the pybullet world: its body, the link holding it and its pose in that link's frame."""

    body: int
    link: int
    position: tuple
    quaternion_xyzw: tuple
    name: str


def scene_shapes(scene: Scene, dtype: torch.dtype = torch.float32, device=None) -> tuple[Shapes, list[str]]:
    """The scene's obstacles as :class:`Shapes`, and their names in Shapes order."""
    boxes = [o for o in scene.obstacles if isinstance(o, Box)]
    cylinders = [o for o in scene.obstacles if isinstance(o, Cylinder)]
    spheres = [o for o in scene.obstacles if isinstance(o, Sphere)]
    shapes = Shapes.build(
        boxes=[(o.position, o.quaternion_xyzw, o.size) for o in boxes],
        cylinders=[(o.position, o.quaternion_xyzw, o.radius, o.height) for o in cylinders],
        spheres=[(o.position, o.radius) for o in spheres],
        dtype=dtype,
        device=device,
    )
    return shapes, [o.name for o in (*boxes, *cylinders, *spheres)]


def densify(path: np.ndarray, max_step: float = MAX_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of a joint path (H, D) so no joint moves more than ``max_step``
    between samples. Returns the samples (K, D) and, for each, the index of the path
    segment it lies on (the waypoint it starts from)."""
    path = np.asarray(path, dtype=np.float64)
    if path.ndim != 2 or len(path) == 0:
        raise ValueError(f"a path must have shape (H, joints), got {path.shape}")
    if len(path) == 1:
        return path.copy(), np.zeros(1, dtype=np.int64)
    moves = np.abs(np.diff(path, axis=0)).max(axis=1)
    moves[~np.isfinite(moves)] = 0  # one step to or from a waypoint that is not finite: the check stops at it
    # the 1e-9 keeps float noise (0.3 / 0.01 = 30.000000000000004) from adding a step
    steps = np.maximum(np.ceil(moves / max_step - 1e-9), 1).astype(np.int64)
    segment = np.repeat(np.arange(len(steps)), steps)
    offsets = np.arange(len(segment)) - np.repeat(np.cumsum(steps) - steps, steps)
    frac = (offsets / steps[segment])[:, None]
    samples = path[segment] + frac * (path[segment + 1] - path[segment])
    return np.concatenate([samples, path[-1:]]), np.concatenate([segment, [len(steps) - 1]])


@dataclass(frozen=True)
class Verdict:
    """The exact checker's judgement of a path."""

    valid: bool
    reason: str | None = None  # why the first bad configuration is bad
    waypoint: int | None = None  # path segment (start waypoint) where it lies
    config: tuple[float, ...] | None = None  # the first bad configuration
    checked: int = 0  # configurations checked


class ExactChecker:
    """pybullet's mesh collision check of the Panda in one scene. Close it, or use ``with``."""

    def __init__(self, scene: Scene, robot: Robot | None = None):
        pb = import_pybullet()
        self._pb = pb
        self.robot = robot or scene_robot(scene)
        self._lower = self.robot.lower.double().cpu().numpy()
        self._upper = self.robot.upper.double().cpu().numpy()
        self.client = pb.connect(pb.DIRECT)
        c = self.client
        try:
            self.body = pb.loadURDF(
                str(self.robot.urdf), useFixedBase=True, flags=pb.URDF_USE_SELF_COLLISION, physicsClientId=c
            )
        except pb.error:
            pb.disconnect(physicsClientId=c)
            raise ValueError(
                f"{self.robot.urdf}: pybullet cannot load this URDF (a mesh it names may be missing or unreadable)"
            ) from None
        self._link_names = {-1: pb.getBodyInfo(self.body, physicsClientId=c)[0].decode()}
        parents, joints = {}, {}
        for j in range(pb.getNumJoints(self.body, physicsClientId=c)):
            info = JointInfo._make(pb.getJointInfo(self.body, j, physicsClientId=c))
            self._link_names[j] = info.link_name.decode()
            parents[j] = info.parent_index
            joints[info.name.decode()] = j
        self._arm = [joints[name] for name in self.robot.joint_names]
        for name in self.robot.chain.fingers:
            if name in joints:
                pb.resetJointState(self.body, joints[name], scene.robot.finger_opening, physicsClientId=c)
        self._disable_adjacent(parents)
        self._obstacles: dict[int, str] = {}
        for o in scene.obstacles:
            self._obstacles[self._add_obstacle(o)] = o.name
        self._held = [self._attach(a, parents) for a in self.robot.attached]

    @property
    def held_bodies(self) -> tuple[HeldBody, ...]:
        """The held objects' pybullet bodies, in ``robot.attached`` order; posed by the last check."""
        return tuple(self._held)

    def _disable_adjacent(self, parents: dict[int, int]) -> None:
        """Links joined to each other (ignoring links without geometry) always touch: skip them."""
        pb, c = self._pb, self.client
        has_geometry = {
            link for link in self._link_names if pb.getCollisionShapeData(self.body, link, physicsClientId=c)
        }

        def geometric_parent(link: int) -> int | None:
            link = parents.get(link, None) if link >= 0 else None
            while link is not None and link not in has_geometry:
                link = parents.get(link) if link >= 0 else None
            return link

        for link in has_geometry:
            parent = geometric_parent(link)
            if parent is not None:
                pb.setCollisionFilterPair(self.body, self.body, link, parent, 0, physicsClientId=c)

    def _attach(self, attached: Attached, parents: dict[int, int]) -> HeldBody:
        """A held box as its own body, moved with its link at every check. It may touch the link
        holding it, that link's parent and the link's children (the fingers)."""
        pb, c = self._pb, self.client
        index = {name: j for j, name in self._link_names.items()}
        if attached.link not in index:
            raise ValueError(f"attached object {attached.box.name!r}: unknown link {attached.link!r}")
        link = index[attached.link]
        box = attached.box
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[s / 2 for s in box.size], physicsClientId=c)
        body = pb.createMultiBody(1.0, shape, physicsClientId=c)  # not static: Bullet skips static-static pairs
        parent = parents.get(link, -1)
        while parent >= 0 and not pb.getCollisionShapeData(self.body, parent, physicsClientId=c):
            parent = parents.get(parent, -1)  # the nearest ancestor with geometry
        for other in [link, parent, *(j for j, p in parents.items() if p == link)]:
            pb.setCollisionFilterPair(body, self.body, -1, other, 0, physicsClientId=c)
        return HeldBody(body, link, box.position, box.quaternion_xyzw, box.name)

    def _add_obstacle(self, o) -> int:
        pb, c = self._pb, self.client
        if isinstance(o, Box):
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[s / 2 for s in o.size], physicsClientId=c)
        elif isinstance(o, Cylinder):
            shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=o.radius, height=o.height, physicsClientId=c)
        else:
            shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=o.radius, physicsClientId=c)
        return pb.createMultiBody(
            0, shape, basePosition=o.position, baseOrientation=o.quaternion_xyzw, physicsClientId=c
        )

    def close(self) -> None:
        if self.client is not None:
            self._pb.disconnect(self.client)
            self.client = None

    def __enter__(self) -> ExactChecker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # interpreter shutdown: pybullet may already be gone
            pass

    # ------------------------------------------------------------------ verdicts

    def limit_violation(self, q) -> str | None:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.robot.dof,):
            return f"expected {self.robot.dof} joint values, got shape {q.shape}"
        if not np.isfinite(q).all():
            return "joint values are not finite"
        outside = np.flatnonzero(~self._joints_inside(q))
        if len(outside):
            i, name = int(outside[0]), self.robot.joint_names[int(outside[0])]
            return f"joint limit: {name} = {q[i]:.4f} outside [{self._lower[i]:.4f}, {self._upper[i]:.4f}]"
        return None

    def _joints_inside(self, samples: np.ndarray) -> np.ndarray:
        """(..., D) bool: each joint value within its limits, with the tolerance (nan: False)."""
        return (samples >= self._lower - LIMIT_TOL) & (samples <= self._upper + LIMIT_TOL)

    def within_limits(self, samples) -> np.ndarray:
        """(...) bool: which configurations of ``samples`` (..., D) :meth:`limit_violation` passes."""
        return self._joints_inside(np.asarray(samples, dtype=np.float64)).all(axis=-1)

    def collision(self, q) -> str | None:
        """Why configuration q (D,) collides, or None if it does not. Limits are not checked."""
        pb, c, body = self._pb, self.client, self.body
        values = [[float(v)] for v, _ in zip(q, self._arm)]
        pb.resetJointStatesMultiDof(body, self._arm, values, physicsClientId=c)  # one call, not one per joint
        for held in self._held:
            # the link's URDF frame, not its inertial frame: fields 4 and 5 of getLinkState
            _, _, _, _, link_position, link_orientation = pb.getLinkState(
                body, held.link, computeForwardKinematics=True, physicsClientId=c
            )
            position, orientation = pb.multiplyTransforms(
                link_position, link_orientation, held.position, held.quaternion_xyzw
            )
            pb.resetBasePositionAndOrientation(held.body, position, orientation, physicsClientId=c)
        pb.performCollisionDetection(physicsClientId=c)
        held_names = {h.body: h.name for h in self._held}
        for contact in map(ContactPoint._make, pb.getContactPoints(physicsClientId=c)):
            if contact.distance >= 0:  # within the contact threshold but not touching
                continue
            a, b, link_a, link_b = contact.body_a, contact.body_b, contact.link_a, contact.link_b
            depth_mm = -contact.distance * 1000
            if a in held_names or b in held_names:
                held, other, other_link = (a, b, link_b) if a in held_names else (b, a, link_a)
                what = (
                    f"obstacle '{self._obstacles[other]}'"
                    if other in self._obstacles
                    else self._link_names[other_link]
                    if other == body
                    else f"held object '{held_names[other]}'"
                )
                return f"held object '{held_names[held]}' collides with {what} ({depth_mm:.1f} mm deep)"
            if a == body and b == body:
                names = sorted((self._link_names[link_a], self._link_names[link_b]))
                return f"self-collision: {names[0]} with {names[1]} ({depth_mm:.1f} mm deep)"
            if a == body or b == body:
                link, other = (link_a, b) if a == body else (link_b, a)
                return (
                    f"{self._link_names[link]} collides with obstacle '{self._obstacles[other]}' "
                    f"({depth_mm:.1f} mm deep)"
                )
        return None

    def config_problem(self, q) -> str | None:
        """Why configuration q (D,) is invalid (limits, then collisions), or None if valid."""
        return self.limit_violation(q) or self.collision(q)

    def check_path(self, path, max_step: float = MAX_STEP) -> Verdict:
        """Judge a joint path (H, D): limits and collisions, densely interpolated."""
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != self.robot.dof:
            raise ValueError(f"a path must have shape (H, {self.robot.dof}), got {path.shape}")
        samples, segment = densify(path, max_step)
        # config_problem at each sample in turn, with the limits checked for all samples at once: pybullet
        # only sees the samples before the first one out of limits (or not finite)
        outside = np.flatnonzero(~self.within_limits(samples))
        first_out = int(outside[0]) if len(outside) else len(samples)
        for k in range(min(first_out + 1, len(samples))):
            q = samples[k]
            problem = self.limit_violation(q) if k == first_out else self.collision(q)
            if problem:
                return Verdict(False, problem, int(segment[k]), tuple(float(v) for v in q), k + 1)
        return Verdict(True, checked=len(samples))


def check_path_reference(checker: ExactChecker, path, max_step: float = MAX_STEP) -> Verdict:
    """:meth:`ExactChecker.check_path` the obvious way, ``config_problem`` at each densified sample in turn:
    the reference that its batched limit check is tested and timed against."""
    samples, segment = densify(np.asarray(path, dtype=np.float64), max_step)
    for k, q in enumerate(samples):
        if problem := checker.config_problem(q):
            return Verdict(False, problem, int(segment[k]), tuple(float(v) for v in q), k + 1)
    return Verdict(True, checked=len(samples))


class SphereChecker:
    """Batched collision check with the robot's spheres: torch, differentiable, any device.

    ``margin`` inflates every sphere (metres): positive values keep planners away from
    obstacles, and the check stays conservative with any margin >= 0.

    ``ends``, the start and goal (D,) that the planner's paths are pinned to, give the paths an allowance
    (:meth:`path_allowance`). The spheres reach up to a few millimetres past the meshes pybullet
    collides, so a start or goal that pybullet passes may still overlap an obstacle under the spheres. A
    pinned end cannot move: without the allowance every path of such a problem would be flagged colliding,
    and a guide would spend its normalised step on an overlap that no update can remove.
    """

    def __init__(
        self,
        scene: Scene,
        robot: Robot,
        *,
        margin: float = 0.0,
        ends: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        self.robot = robot
        self.shapes, self.obstacle_names = scene_shapes(scene, robot.dtype, robot.device)
        self.margin = margin
        # The obstacle spheres' broad-phase arrays: anchors (Ao,), each sphere's group (So,) and reach (So,).
        obstacle = robot.obstacle_spheres
        self._anchors = robot.anchors[: robot.obstacle_groups]
        self._group, self._reach = robot.sphere_group[:obstacle], robot.sphere_reach[:obstacle]
        self.radii = robot.sphere_radii[:obstacle]  # (So,)
        self.self_pairs = self_collision_pairs(robot)
        self._link_pairs = _group_by_link_pair(robot, self.self_pairs)
        self.end_overlap = self._end_overlap(ends)

    @functools.cached_property
    def kernel_checker(self) -> KernelChecker:
        """The obstacles, self pairs and ends' allowances as the compiled kernel reads them."""
        shapes = self.shapes.to(device="cpu", dtype=torch.float64)
        b, c, s = len(shapes.box_center), len(shapes.cyl_center), len(shapes.sphere_center)
        size = torch.zeros(b + c + s, 3, dtype=torch.float64)
        size[:b] = shapes.box_half_size
        size[b : b + c, 0], size[b : b + c, 1] = shapes.cyl_radius, shapes.cyl_half_height
        size[b + c :, 0] = shapes.sphere_radius
        pairs, (i, j) = self._link_pairs, self.self_pairs
        return KernelChecker(
            obstacle_kind=[BOX] * b + [CYLINDER] * c + [SPHERE] * s,
            obstacle_center=_numpy(torch.cat([shapes.box_center, shapes.cyl_center, shapes.sphere_center])),
            obstacle_rotation=_numpy(
                torch.cat([shapes.box_rotation, shapes.cyl_rotation, torch.eye(3, dtype=torch.float64).expand(s, 3, 3)])
            ),
            obstacle_size=_numpy(size),
            pair_i=_numpy(i[pairs.order]),
            pair_j=_numpy(j[pairs.order]),
            link_pair_a=_numpy(pairs.a),
            link_pair_b=_numpy(pairs.b),
            link_pair_start=_numpy(pairs.starts),
            link_pair_count=_numpy(pairs.counts),
            end_overlap=_numpy(self.end_overlap),
        )

    def _end_overlap(self, ends: tuple[np.ndarray, np.ndarray] | None) -> torch.Tensor:
        """(2, So, O): how far each obstacle sphere, grown by the margin, reaches into each obstacle at the
        start and at the goal (plus ``PIN_SLACK`` where it does), 0 elsewhere and without ``ends``."""
        robot, count = self.robot, self.shapes.count
        if ends is None or not count:
            return torch.zeros(2, len(self.radii), count, dtype=robot.dtype, device=robot.device)
        q = torch.as_tensor(np.stack([np.asarray(e, dtype=np.float64) for e in ends]), device=robot.device)
        with torch.no_grad():
            d = sphere_signed_distance(self.shapes, self.obstacle_centers(q.to(robot.dtype)), self.radii + self.margin)
        return torch.where(d < 0, PIN_SLACK - d, torch.zeros_like(d))

    def pin_weights(self, waypoints: int) -> torch.Tensor:
        """(2, H): how much of the start's and of the goal's overlap waypoint h of an H-waypoint path is
        allowed, ``max(0, 1 - tau / PIN_FADE)`` and ``max(0, 1 - (1 - tau) / PIN_FADE)`` at
        ``tau = h / (H - 1)``: all of it at the end itself, none beyond ``PIN_FADE`` of the path."""
        tau = torch.arange(waypoints, dtype=torch.float64) / max(waypoints - 1, 1)
        weights = torch.stack([1 - tau / PIN_FADE, 1 - (1 - tau) / PIN_FADE]).clamp_min(0)
        return weights.to(self.robot.dtype).to(self.robot.device)

    def path_allowance(self, waypoints: int) -> torch.Tensor:
        """(H, So, O) metres by which obstacle sphere s may overlap obstacle o at waypoint h of a path from the
        start to the goal: ``w_start(h) * overlap_start[s, o] + w_goal(h) * overlap_goal[s, o]``
        (:meth:`pin_weights`). Zero for a checker without ``ends``: then every overlap counts."""
        w = self.pin_weights(waypoints)
        return w[0, :, None, None] * self.end_overlap[0] + w[1, :, None, None] * self.end_overlap[1]

    def obstacle_centers(self, q: torch.Tensor) -> torch.Tensor:
        """(..., 7) -> (..., So, 3) world centres of the obstacle spheres."""
        return self.robot.spheres(q)[..., : len(self.radii), :]

    def distance_bound(self, centers: torch.Tensor) -> torch.Tensor:
        """(..., So, 3) obstacle sphere centres -> (..., So) a lower bound on each centre's signed distance to
        the obstacles.

        The broad phase: the exact distance of each link's anchor sphere, less the sphere's rigid offset from it
        (distances are 1-Lipschitz), so only about a fifth of the points are evaluated. No gradient.
        Compiled twin: ``gpd_viz.kernel.guide._anchor_distances``.
        """
        with torch.no_grad():
            anchor = signed_distance(self.shapes, centers[..., self._anchors, :]).amin(-1)  # (..., Ao)
            return anchor[..., self._group] - self._reach - BROAD_SLACK

    def obstacle_hits(
        self, centers: torch.Tensor, bound: torch.Tensor | None = None, allowance: torch.Tensor | None = None
    ) -> torch.Tensor:
        """(..., So, 3) obstacle sphere centres -> (...) bool: some sphere, grown by the margin, penetrates an
        obstacle deeper than ``allowance`` allows (default: none; :meth:`path_allowance` (H, So, O) for paths
        whose centres are (..., H, So, 3): its axes are the trailing ones of the centres', repeated over the rest).

        Exact distances only where ``bound`` (default :meth:`distance_bound`) allows a penetration.
        """
        hit = torch.zeros(centers.shape[:-2], dtype=torch.bool, device=centers.device)
        if not self.shapes.count:
            return hit
        with torch.no_grad():
            radii = self.radii + self.margin
            bound = self.distance_bound(centers) if bound is None else bound
            candidates = (bound < radii).flatten().nonzero()[:, 0]
            spheres = radii.shape[0]
            d = signed_distance(self.shapes, centers.reshape(-1, 3)[candidates])  # (K, O)
            if allowance is not None:
                rows = allowance.reshape(-1, d.shape[-1])  # flat index into centres mod its rows = its row
                d = d + rows[candidates % rows.shape[0]]
            inside = d.amin(-1) - radii[candidates % spheres] < 0
            hit.view(-1)[candidates[inside] // spheres] = True
            return hit

    def close_self_pairs(self, centers: torch.Tensor, within: float) -> tuple[torch.Tensor, torch.Tensor]:
        """Which (configuration, pair) of (..., S, 3) centres and ``self_pairs`` have a gap below ``within``.

        A broad phase keeps a link pair's sphere pairs only where the balls around the two anchors
        (:attr:`Robot.anchor_bound`) come closer than ``within``; the kept gaps are then computed exactly.
        Returns indices (K,) into the flattened configurations and into the pairs. No gradient.
        Compiled twin: ``gpd_viz.kernel.guide._self_terms``.
        """
        robot = self.robot
        a, b, counts, starts, order = self._link_pairs
        spheres = centers.shape[-2]
        with torch.no_grad():
            anchor = centers.reshape(-1, spheres, 3)[:, robot.anchors]  # (M, A, 3)
            gap = (anchor[:, a] - anchor[:, b]).norm(dim=-1) - robot.anchor_bound[a] - robot.anchor_bound[b]
            config, link_pair = (gap < within + BROAD_SLACK).nonzero(as_tuple=True)
            # Expand each kept link pair to its sphere pairs, a contiguous run of ``order``.
            n = counts[link_pair]
            offset = starts[link_pair] - (n.cumsum(0) - n)
            config, offset = config.repeat_interleave(n), offset.repeat_interleave(n)
            pair = order[offset + torch.arange(len(config), device=config.device)]
            close = self.self_gap(centers, config, pair) < within
            return config[close], pair[close]

    def self_gap(self, centers: torch.Tensor, config: torch.Tensor, pair: torch.Tensor) -> torch.Tensor:
        """(K,) gaps between the spheres of ``self_pairs[pair]`` in flattened configurations ``config``."""
        i, j = self.self_pairs[0][pair], self.self_pairs[1][pair]
        spheres, radii = centers.shape[-2], self.robot.sphere_radii
        flat = centers.reshape(-1, 3)  # index_select on rows: much faster than a 2-D gather
        apart = flat.index_select(0, config * spheres + i) - flat.index_select(0, config * spheres + j)
        return apart.norm(dim=-1) - radii[i] - radii[j]

    def obstacle_distance(self, q: torch.Tensor) -> torch.Tensor:
        """(..., 7) -> (..., So, O) signed distance of every obstacle sphere to every obstacle."""
        return sphere_signed_distance(self.shapes, self.obstacle_centers(q), self.radii + self.margin)

    def self_distance(self, q: torch.Tensor) -> torch.Tensor:
        """(..., 7) -> (..., P) signed distance between the sphere pairs of links that can meet."""
        centers = self.robot.spheres(q)
        i, j = self.self_pairs
        gap = (centers[..., i, :] - centers[..., j, :]).norm(dim=-1)
        return gap - self.robot.sphere_radii[i] - self.robot.sphere_radii[j] - 2 * self.margin

    def in_collision(self, q: torch.Tensor, self_collision: bool = True) -> torch.Tensor:
        """(..., 7) -> (...) bool: some sphere touches an obstacle (or, optionally, another link)."""
        with torch.no_grad():
            centers = self.robot.spheres(q)
            hit = self.obstacle_hits(centers[..., : len(self.radii), :])
            if self_collision:
                hit.view(-1)[self.close_self_pairs(centers, 2 * self.margin)[0]] = True
            return hit

    def valid(self, q: torch.Tensor) -> torch.Tensor:
        """(..., 7) -> (...) bool: within limits and collision-free under the sphere model."""
        return self.robot.within_limits(q, LIMIT_TOL) & ~self.in_collision(q)


def compare_with_exact(scene: Scene, robot: Robot, q: torch.Tensor) -> dict[str, np.ndarray]:
    """Collisions of configurations q (K, 7) by the spheres and by pybullet, for measuring
    the sphere model: boolean arrays ``sphere_obstacle``, ``exact_obstacle``,
    ``sphere_self`` and ``exact_self`` of shape (K,)."""
    spheres = SphereChecker(scene, robot)
    with torch.no_grad():
        out = {
            "sphere_obstacle": (spheres.obstacle_distance(q) < 0).flatten(-2).any(-1).cpu().numpy(),
            "sphere_self": (spheres.self_distance(q) < 0).any(-1).cpu().numpy(),
        }
    with ExactChecker(scene, robot) as exact:
        reasons = [exact.collision(row) or "" for row in q.double().cpu().numpy()]
    out["exact_obstacle"] = np.array(["obstacle" in r for r in reasons])
    out["exact_self"] = np.array([r.startswith("self") for r in reasons])
    return out


class LinkPairs(NamedTuple):
    """Sphere pairs sorted by the link pair they join (the self-pair broad phase's runs)."""

    a: torch.Tensor  # (K,) the anchor groups of each link pair
    b: torch.Tensor  # (K,)
    counts: torch.Tensor  # (K,) its sphere pairs, a run of ``order``
    starts: torch.Tensor  # (K,) where the run starts
    order: torch.Tensor  # (P,) indices into the pairs


def _group_by_link_pair(robot: Robot, pairs: tuple[torch.Tensor, torch.Tensor]) -> LinkPairs:
    groups = len(robot.anchors)
    key = robot.sphere_group[pairs[0]] * groups + robot.sphere_group[pairs[1]]
    order = key.argsort(stable=True)
    keys, counts = key[order].unique_consecutive(return_counts=True)
    return LinkPairs(keys // groups, keys % groups, counts, counts.cumsum(0) - counts, order)


def _numpy(t: torch.Tensor) -> np.ndarray:
    return t.detach().cpu().numpy()


def self_collision_pairs(robot: Robot) -> tuple[torch.Tensor, torch.Tensor]:
    """Sphere index pairs (i, j) for the self-collision check.

    Links two or more joints apart along the chain can meet (the wrist folding onto
    the forearm, the hand onto the upper arm). Covering spheres of nearby links
    overlap where the meshes only come close, so sphere pairs that overlap in more
    than ``SELF_OVERLAP`` of uniformly random configurations are structural
    neighbours and are left out (the sphere analogue of MoveIt's "always in
    collision" pairs). Measured on 3,000 random configurations, the remaining
    pairs miss none of pybullet's self-collisions (tests/test_collision.py).
    """
    i, j = _self_pairs_cpu(str(robot.urdf), str(robot.spheres_file), robot.finger_opening, robot.dtype, robot.attached)
    return i.to(robot.device), j.to(robot.device)


@functools.lru_cache(maxsize=8)
def _self_pairs_cpu(
    urdf: str, spheres: str, finger_opening: float, dtype: torch.dtype, attached: tuple
) -> tuple[torch.Tensor, torch.Tensor]:
    """The pairs of :func:`self_collision_pairs`, computed once per robot set-up (every
    SphereChecker, one per scene, would otherwise redo the estimate on ``SELF_PAIR_SAMPLES`` configurations).
    A held object's spheres rank with the link holding it."""
    robot = Robot(urdf, finger_opening, dtype=dtype, attached=attached, spheres=spheres)
    rank_of = _chain_ranks(robot)
    first = robot.self_first
    rank = torch.tensor([rank_of[int(k)] for k in robot.sphere_link[first:]])
    i, j = torch.triu_indices(len(rank), len(rank), offset=1)
    far = (rank[i] - rank[j]).abs() >= SELF_GAP
    i, j = i[far] + first, j[far] + first
    generator = torch.Generator().manual_seed(0)
    lower, upper = robot.lower, robot.upper
    q = lower + (upper - lower) * torch.rand(SELF_PAIR_SAMPLES, robot.dof, generator=generator, dtype=lower.dtype)
    with torch.no_grad():
        c = robot.spheres(q)
        r = robot.sphere_radii
        overlap = ((c[:, i] - c[:, j]).norm(dim=-1) < r[i] + r[j]).float().mean(0)
    keep = overlap <= SELF_OVERLAP
    return i[keep], j[keep]


def _chain_ranks(robot: Robot) -> dict[int, int]:
    """Each link's place along the chain from the base to the hand, counting only links with spheres
    (panda_link0..7 and panda_hand: 0..8). Links off that chain (the fingers) rank with the chain link
    they hang from."""
    parents = robot.link_parents
    chain = [robot.link_index(robot.tool_link)]
    while parents[chain[-1]] >= 0:
        chain.append(parents[chain[-1]])
    with_spheres = set(robot.sphere_link[robot.self_first :].tolist())
    rank = {link: k for k, link in enumerate(link for link in reversed(chain) if link in with_spheres)}
    for link in range(len(parents)):  # parents come before children
        if link not in rank and parents[link] >= 0:
            rank[link] = rank.get(parents[link], 0)
    return rank
