"""One scene drawn in viser: obstacles, the Panda at the start, a translucent ghost at the goal.

Everything about a scene that can fail (reading the robot's URDF, the planning problem)
happens in :func:`prepare`, before anything is sent to a browser, so a bad scene never
leaves a half-drawn view. :func:`prepare` builds the planners' :class:`~gpd_viz.planners.Context`,
and the ghost stands at that context's goal: the goal the planner plans to, solved once
(:func:`gpd_viz.validity.resolve_goal`, with the exact checker). :class:`SceneView` then
only draws, and :func:`frame_camera` points a client's camera at the result.

Scenes store quaternions in x y z w order, viser wants w x y z: every conversion goes
through :func:`wxyz_from_xyzw`.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
import viser
import viser.transforms as vtf
import yourdfpy
from viser.extras import ViserUrdf

from ..planners import Context, ProblemError
from ..robot import Robot, scene_robot
from ..scene import Box, Cylinder, Obstacle, PoseGoal, Scene, SceneError, Sphere
from ..validity import check_problem
from .display_meshes import lighten

OBSTACLE_COLORS = {Box: (196, 168, 132), Cylinder: (150, 160, 176), Sphere: (206, 128, 112)}
GHOST_COLOR = (70, 200, 120)
HELD_COLOR = (90, 140, 220)  # boxes held in the hand
GHOST_OPACITY = 0.35
# Link origins sit inside the links; pad them so the outline covers the meshes too
# (the hand and fingers reach about 0.1 m past the last origin).
LINK_MARGIN = 0.15
UP = np.array([0.0, 0.0, 1.0])
# Where the camera looks from: behind the robot, to its left and well above. Shelves,
# cubbies and drawers stand in front of the robot (+x) and open towards it, so this
# looks into them over the robot's shoulder; from the front or the side their walls
# would hide the arm.
VIEW_DIRECTION = np.array([-0.8, 0.7, 0.9]) / np.linalg.norm([-0.8, 0.7, 0.9])
CAMERA_FOV = math.radians(50)  # vertical; viser's default 75 degrees distorts the scene's edges
FRAME_MARGIN = 1.1  # distance factor: a little room around the outline


def wxyz_from_xyzw(quaternion_xyzw) -> tuple[float, float, float, float]:
    x, y, z, w = quaternion_xyzw
    return (w, x, y, z)


def read_urdf(path: str) -> yourdfpy.URDF:
    """The URDF with its full visual meshes; ``package://`` names resolve against the URDF's folder."""
    folder = Path(path).parent

    def resolve(fname: str) -> str:  # yourdfpy passes the name as the keyword ``fname``
        # pybullet_data's panda.urdf names its meshes package://meshes/..., relative to itself.
        prefix = "package://"
        if fname.startswith(prefix):
            fname = fname[len(prefix) :]
        return str(folder / fname)

    return yourdfpy.URDF.load(path, filename_handler=resolve)


@functools.lru_cache(maxsize=4)
def load_urdf(path: str) -> yourdfpy.URDF:
    """The URDF as the browser draws it: its visual meshes made light (:func:`lighten`).

    Cached: loading the Panda's meshes takes seconds, and the arm and the goal ghost
    of every scene share one model (ViserUrdf only reads it, except in ``update_cfg``).
    """
    return lighten(read_urdf(path))


@dataclass(frozen=True)
class PreparedScene:
    """A scene checked against the robot, with all that drawing and planning it need."""

    scene: Scene
    urdf: yourdfpy.URDF
    robot: Robot  # the scene's, in float64
    goal_joints: np.ndarray | None  # (D,) the planner's goal; None when IK found no solution for a pose goal
    goal_problem: str | None  # why goal_joints is None
    outline: np.ndarray  # (N, 3) points whose convex hull holds the robot (at start and goal), goal and obstacles
    held: tuple[tuple[Box, np.ndarray, bool], ...] = ()  # held boxes: world pose (4, 4) at start / at goal (True)
    context: Context | None = None  # the planners' context; None when the problem is invalid
    problem: str | None = None  # why there is no context

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return self.outline.min(axis=0), self.outline.max(axis=0)


def prepare(scene: Scene, device: str = "cpu", seed: int = 0) -> PreparedScene:
    """Load the scene's robot, build its planning context (which solves the goal, IK seeded with
    ``seed`` as bench seeds it), outline it.

    Raises SceneError for an unusable robot or goal link; an invalid problem (start or goal) is
    reported in ``problem``. The caller owns ``context`` (close it when the scene goes).
    """
    robot = scene_robot(scene, dtype=torch.float64)
    try:
        urdf = load_urdf(str(robot.urdf))
    # What reading a URDF for viser raises: a missing mesh, bad XML (lxml's errors are SyntaxErrors).
    except (OSError, ValueError, SyntaxError) as e:
        raise SceneError(scene.source, "robot.urdf", f"cannot load {robot.urdf}: {e}") from None
    context, problem, goal_joints, goal_problem = _context(scene, device, seed)
    configurations = [np.asarray(scene.start)] + ([goal_joints] if goal_joints is not None else [])
    link_origins = robot.link_transforms(torch.tensor(np.stack(configurations)))[..., :3, 3].reshape(-1, 3).numpy()
    corners = [_box_corners(origin, np.eye(3), np.full(3, LINK_MARGIN)) for origin in link_origins]
    corners += [
        _box_corners(np.asarray(o.position), _rotation(o.quaternion_xyzw), _half_size(o)) for o in scene.obstacles
    ]
    if isinstance(scene.goal, PoseGoal):  # its axes are drawn even when IK finds no arm to reach them
        corners.append(_box_corners(np.asarray(scene.goal.position), np.eye(3), np.full(3, LINK_MARGIN)))
    poses = robot.held_poses(torch.tensor(np.stack(configurations))).numpy()  # (K, A, 4, 4)
    held = tuple(
        (a.box, poses[k, i], k == 1) for k in range(len(configurations)) for i, a in enumerate(scene.robot.attached)
    )
    return PreparedScene(scene, urdf, robot, goal_joints, goal_problem, np.concatenate(corners), held, context, problem)


def _context(scene: Scene, device: str, seed: int) -> tuple[Context | None, str | None, np.ndarray | None, str | None]:
    """The planning context, why there is none, the goal joints and why there are none."""
    try:
        context = Context.build(scene, device=device, seed=seed)
    except ProblemError as e:
        # Nothing can be planned (say, the start collides); the ghost still shows the goal as the
        # planner resolves it, when it can be resolved.
        report = check_problem(scene, seed=seed)
        goal = None if report.goal is None else np.asarray(report.goal, dtype=np.float64)
        return None, str(e), goal, None if goal is not None else report.goal_problem
    return context, None, context.goal, None


def _rotation(quaternion_xyzw) -> np.ndarray:
    return vtf.SO3(np.asarray(wxyz_from_xyzw(quaternion_xyzw))).as_matrix()


def _half_size(obstacle: Obstacle) -> np.ndarray:
    """Half the edges of the obstacle's box in its own frame."""
    if isinstance(obstacle, Box):
        return np.asarray(obstacle.size) / 2
    if isinstance(obstacle, Cylinder):
        return np.array([obstacle.radius, obstacle.radius, obstacle.height / 2])
    return np.full(3, obstacle.radius)


def _box_corners(center: np.ndarray, rotation: np.ndarray, half_size: np.ndarray) -> np.ndarray:
    """The 8 corners (8, 3) of a box in the world."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)])
    return center + (signs * half_size) @ rotation.T


def urdf_configuration(urdf: yourdfpy.URDF, arm_joints, finger_opening: float) -> np.ndarray:
    """The URDF's actuated joint vector: the arm's revolute joints (root to tool, as
    :class:`~gpd_viz.robot.Chain` orders them) set to ``arm_joints``, prismatic fingers at the opening."""
    arm = _arm_joints(urdf)
    if len(arm) != len(arm_joints):
        raise ValueError(f"{len(arm_joints)} joint values for a URDF with {len(arm)} arm joints: {', '.join(arm)}")
    values = dict(zip(arm, map(float, arm_joints)))
    return np.array([values.get(name, finger_opening) for name in urdf.actuated_joint_names])


def _arm_joints(urdf: yourdfpy.URDF) -> list[str]:
    """The actuated revolute joints ordered by depth in the tree (a serial arm has one per depth)."""
    by_child = {joint.child: joint for joint in urdf.joint_map.values()}

    def depth(joint) -> int:
        k = 0
        while joint.parent in by_child:
            joint, k = by_child[joint.parent], k + 1
        return k

    revolute = [name for name in urdf.actuated_joint_names if urdf.joint_map[name].type == "revolute"]
    return sorted(revolute, key=lambda name: depth(urdf.joint_map[name]))


class SceneView:
    """What browsers show of a scene; :meth:`show` replaces the previous scene.

    Obstacles, ground and goal frame are redrawn per scene. The two robots (the arm at
    the start, the ghost at the goal) stay and only move: their meshes are megabytes,
    sent again only when a scene brings another URDF.

    Whatever is redrawn gets a fresh node name (``/scene_3``, ``/robot_2``): with viser
    1.1.1, removing nodes and adding ones of the same names in one update left browsers
    drawing the new boxes with the old ones' poses and sizes.
    """

    def __init__(self, server: viser.ViserServer):
        self._server = server
        self._names_used = 0  # numbers the node names above
        self._scene_root: viser.FrameHandle | None = None  # obstacles, ground and goal frame
        self._robot_root: viser.FrameHandle | None = None
        self._ghost_root: viser.FrameHandle | None = None
        self._urdf: yourdfpy.URDF | None = None  # the model both robots were built from
        self.robot: ViserUrdf | None = None  # the arm at the start configuration
        self.goal_robot: ViserUrdf | None = None

    def show(self, prepared: PreparedScene) -> None:
        with self._server.atomic():  # clients switch from the old scene to the new one in one frame
            self._add_scene(prepared)
            if prepared.urdf is not self._urdf:
                self._add_robots(prepared.urdf)
            opening = prepared.scene.robot.finger_opening
            # Both robots share one URDF model; update_cfg poses it, then reads it.
            self.robot.update_cfg(urdf_configuration(prepared.urdf, prepared.scene.start, opening))
            self._ghost_root.visible = prepared.goal_joints is not None
            if prepared.goal_joints is not None:
                self.goal_robot.update_cfg(urdf_configuration(prepared.urdf, prepared.goal_joints, opening))

    def _fresh_root(self, name: str, old: viser.FrameHandle | None) -> viser.FrameHandle:
        """A new, uniquely named frame replacing ``old`` and everything below it."""
        if old is not None:
            old.remove()
        self._names_used += 1
        return self._server.scene.add_frame(f"/{name}_{self._names_used}", show_axes=False)

    def _add_scene(self, prepared: PreparedScene) -> None:
        self._scene_root = self._fresh_root("scene", self._scene_root)
        root = self._scene_root.name
        self._add_ground(f"{root}/ground", prepared)
        for index, obstacle in enumerate(prepared.scene.obstacles):
            self._add_obstacle(f"{root}/obstacles/{index}", obstacle)
        for index, (box, pose, at_goal) in enumerate(prepared.held):
            color = (*GHOST_COLOR, GHOST_OPACITY) if at_goal else (*HELD_COLOR, 1.0)
            self._server.scene.add_box(
                f"{root}/held/{index}",
                color=color[:3],
                opacity=color[3],
                dimensions=box.size,
                position=pose[:3, 3],
                wxyz=vtf.SO3.from_matrix(pose[:3, :3]).wxyz,
            )
        goal = prepared.scene.goal
        if isinstance(goal, PoseGoal):
            self._server.scene.add_frame(
                f"{root}/goal_pose",
                axes_length=0.12,
                axes_radius=0.006,
                position=goal.position,
                wxyz=wxyz_from_xyzw(goal.quaternion_xyzw),
            )

    def _add_robots(self, urdf: yourdfpy.URDF) -> None:
        self._robot_root = self._fresh_root("robot", self._robot_root)
        self.robot = ViserUrdf(self._server, urdf, root_node_name=self._robot_root.name)
        self._ghost_root = self._fresh_root("goal_robot", self._ghost_root)
        self.goal_robot = ViserUrdf(
            self._server, urdf, root_node_name=self._ghost_root.name, mesh_color_override=(*GHOST_COLOR, GHOST_OPACITY)
        )
        self._urdf = urdf

    def _add_ground(self, name: str, prepared: PreparedScene) -> None:
        # A square grid on z = 0 around the robot base, just large enough for the scene.
        reach = np.abs(prepared.outline[:, :2]).max()
        size = 2 * math.ceil(reach * 2 + 0.5) / 2  # whole half-metres past the scene
        self._server.scene.add_grid(name, width=size, height=size, cell_size=0.1, section_size=0.5)

    def _add_obstacle(self, name: str, obstacle: Obstacle) -> None:
        scene_api = self._server.scene
        color = OBSTACLE_COLORS[type(obstacle)]
        pose = dict(position=obstacle.position, wxyz=wxyz_from_xyzw(obstacle.quaternion_xyzw))
        if isinstance(obstacle, Box):
            scene_api.add_box(name, color=color, dimensions=obstacle.size, **pose)
        elif isinstance(obstacle, Cylinder):
            # viser's cylinder, like the scene's, is centred with its axis along local z.
            scene_api.add_cylinder(name, radius=obstacle.radius, height=obstacle.height, color=color, **pose)
        else:
            scene_api.add_icosphere(name, radius=obstacle.radius, color=color, **pose)


def frame_camera(camera: viser.CameraHandle, prepared: PreparedScene) -> None:
    """Point a client's camera so the scene's outline just fits its canvas, +z up."""
    low, high = prepared.bounds
    center = (low + high) / 2
    forward = -VIEW_DIRECTION
    right = np.cross(forward, UP)
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    tan_up = math.tan(CAMERA_FOV / 2)
    tan_across = tan_up * camera.aspect
    # A point at offset o from the centre, seen from center - d * forward, is at depth
    # d + o.forward; it is in view once |o.right| <= depth * tan_across (same for up).
    offsets = prepared.outline - center
    depth_needed = np.maximum(np.abs(offsets @ right) / tan_across, np.abs(offsets @ up) / tan_up)
    distance = FRAME_MARGIN * float(np.max(depth_needed - offsets @ forward))
    with camera.client.atomic():
        camera.fov = CAMERA_FOV
        camera.up_direction = UP
        camera.position = center - distance * forward
        camera.look_at = center  # after position: setting position moves look_at along with it
