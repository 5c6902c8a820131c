"""A run drawn in viser: one diffusion step's samples, gradients and best trajectory, and the stitching.

Every run gets fresh scene nodes (see :class:`~gpd_viz.viz.scene_view.SceneView` for
why names are not reused); within a run, showing another step only assigns new
arrays to the existing nodes, so a scrub is one small update per node.

Colours: samples run from blue (lowest cost at this step) to orange (highest); the
best sample (lowest cost among the free ones) is thick and black; each guide has its own
colour for its control polygons (light) and gradient arrows. Stitching: colliding windows
red, RRT-Connect stitches yellow, the final path green and thickest. :data:`LEGEND` says so in the panel.

At 7 guides x 32 samples every sample's arrows and paths hid the robot: by default each guide's arrows are
drawn for its best and worst sample only, each capped at :data:`ARROW_CAP`, and above :data:`MANY_SAMPLES`
samples the paths of each guide's lowest-cost samples only.

A focused sample (:mod:`gpd_viz.viz.focus`) has the control polygon and arrow nodes to itself,
its path is drawn thick in magenta, and the other samples' paths stay on in light grey.
"""

from __future__ import annotations

import numpy as np
import torch
import viser
import viser.transforms as vtf
import yourdfpy
from viser.extras import ViserUrdf

from ..robot import Robot
from .history import StepFrame
from .scene_view import urdf_configuration
from .stitch_trace import StitchTrace

GUIDE_COLORS = (
    (230, 25, 75),
    (60, 180, 75),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 240, 240),
    (240, 50, 230),
)
GUIDE_COLOR_NAMES = ("red", "green", "blue", "orange", "purple", "cyan", "magenta")
LOW_COST, HIGH_COST = np.array([40, 150, 255]), np.array([255, 140, 0])
BEST_COLOR = (15, 15, 15)
FOCUS_COLOR, DIM_COLOR = (220, 0, 140), (205, 205, 205)
WINDOW_COLOR, STITCH_COLOR, FINAL_COLOR = (230, 30, 30), (255, 200, 0), (30, 190, 60)
WAYPOINT_GHOST = (40, 110, 230, 0.45)
COMPARED_COLOR = (0, 128, 118)  # teal: another kept run, drawn beside the one on show
COMPARED_LIGHTEN = 0.45  # its paths other than the best: this share of the way to white
# Drawn lengths: an arrow is capped so that no sample's update reaches across the scene at any scale.
ARROW_CAP = 0.08  # m
MANY_SAMPLES = 64  # above this many samples: the 64 lowest-cost paths, thinner, hidden once stitched
CONTROL_LIGHTEN = 0.55  # control polygons and points, a share of the way to white: behind the paths, not on them
EMPTY = np.zeros((1, 2, 3), dtype=np.float32)  # viser wants at least one segment; hidden nodes hold this
# Per-vertex from the start for nodes whose colours change per step: viser 1.1 draws a segment node made
# with one colour in grey once it gets per-vertex colours (when the browser drew it before the update).
EMPTY_COLORS = np.zeros((1, 2, 3), dtype=np.uint8)


LEGEND = (
    "**Colours:** paths blue (low cost at this step) to orange (high); **black**: the best sample; light: "
    "control polygons and points, in their guide's colour; arrows: each guide's pull on its best and worst "
    "sample (magenta: the focused sample); stitching: red windows collide, yellow stitches, **green** the "
    "final path; **teal**: the run chosen in *Compare with*."
)


def guide_color(index: int) -> tuple[int, int, int]:
    return GUIDE_COLORS[index % len(GUIDE_COLORS)]


def polylines(points: np.ndarray) -> np.ndarray:
    """(..., K, 3) polylines -> (M, 2, 3) segments, all of them in one array."""
    segments = np.stack([points[..., :-1, :], points[..., 1:, :]], axis=-2)
    return segments.reshape(-1, 2, 3).astype(np.float32)


def drawn_waypoints(horizon: int) -> np.ndarray:
    """Every other waypoint and the last: the paths are smooth, and a 7 x 32 scrub sends half the points."""
    return np.unique(np.r_[0:horizon:2, horizon - 1])


def lighten(rgb: np.ndarray, share: float) -> np.ndarray:
    """Colours (..., 3) uint8 moved ``share`` of the way to white: viser's lines and points have no opacity."""
    return (rgb + share * (255 - rgb.astype(float))).astype(np.uint8)


def arrow_samples(cost: np.ndarray, every: bool) -> np.ndarray:
    """(N,) one guide's costs -> the samples whose arrows are drawn: all, or its best and worst at this step
    (where the guide pulls hardest and where it has least to do)."""
    return np.arange(len(cost)) if every else np.unique([int(cost.argmin()), int(cost.argmax())])


def shown_samples(cost: np.ndarray, every: bool) -> np.ndarray:
    """(G, N) costs -> (G, K) the samples whose paths and control polygons are drawn: all of them, or with more
    than MANY_SAMPLES in all, each guide's K = MANY_SAMPLES // G lowest-cost ones at this step."""
    g, n = cost.shape
    if every or g * n <= MANY_SAMPLES:
        return np.broadcast_to(np.arange(n), (g, n))
    return np.argsort(cost, axis=1, kind="stable")[:, : max(1, MANY_SAMPLES // g)]


def arrow_ends(start: np.ndarray, moved: np.ndarray, scale: float, cap: float = ARROW_CAP) -> np.ndarray:
    """(M, 3) arrow starts and the guided update's ends -> (M, 3) drawn ends: ``scale`` times the displacement,
    no longer than ``cap``, in its direction."""
    d = scale * (moved - start)
    length = np.linalg.norm(d, axis=-1, keepdims=True)
    return start + d * np.minimum(1.0, cap / np.maximum(length, 1e-12))


def cost_colors(cost: np.ndarray, segments_each: int) -> np.ndarray:
    """(G, N) costs -> (G * N * segments_each, 2, 3) colours, blue (low) to orange (high) on a log scale."""
    level = np.log1p(np.maximum(cost, 0)).ravel()
    span = level.max() - level.min()
    share = (level - level.min()) / span if span > 0 else np.zeros_like(level)
    rgb = (LOW_COST + share[:, None] * (HIGH_COST - LOW_COST)).astype(np.uint8)
    return np.broadcast_to(rgb[:, None, None, :], (len(rgb), segments_each, 2, 3)).reshape(-1, 2, 3)


class RunView:
    """The nodes of one run in the 3D view, plus the waypoint ghost robot shared by all runs."""

    def __init__(self, server: viser.ViserServer, urdf: yourdfpy.URDF, finger_opening: float):
        self._server = server
        self._runs = 0
        self._many = False  # this run has more than MANY_SAMPLES samples
        self._root: viser.FrameHandle | None = None
        self._urdf, self._opening = urdf, finger_opening
        # The ghost's meshes are sent once per server, not once per run.
        self._ghost_root = server.scene.add_frame("/waypoint_robot", show_axes=False, visible=False)
        self._ghost = ViserUrdf(server, urdf, root_node_name=self._ghost_root.name, mesh_color_override=WAYPOINT_GHOST)
        self._held_robot: Robot | None = None
        self._held: list[viser.BoxHandle] = []
        self._held_made = 0  # for fresh node names
        self._compared: tuple[viser.LineSegmentsHandle, viser.LineSegmentsHandle] | None = None  # paths, best

    def set_robot(self, urdf: yourdfpy.URDF, finger_opening: float) -> None:
        """A scene with another URDF: rebuild the ghost from it."""
        if urdf is not self._urdf:
            self._ghost_root.remove()
            self._ghost_root = self._server.scene.add_frame(
                f"/waypoint_robot_{self._runs}", show_axes=False, visible=False
            )
            self._ghost = ViserUrdf(
                self._server, urdf, root_node_name=self._ghost_root.name, mesh_color_override=WAYPOINT_GHOST
            )
            self._urdf = urdf
        self._opening = finger_opening

    @property
    def ghost(self) -> ViserUrdf:
        """The waypoint ghost robot."""
        return self._ghost

    @property
    def layers(self) -> dict[str, viser.SceneNodeHandle]:
        """The run's diffusion nodes by their name under the run's frame (``control_polygons``,
        ``gradients/0`` ...); empty before the first run."""
        if self._root is None:
            return {}
        nodes = (self._control, self._control_points, self._paths, self._best, self._focused, *self._arrows)
        return {node.name.removeprefix(f"{self._root.name}/"): node for node in (*nodes, *self._tips)}

    @property
    def held(self) -> tuple[viser.BoxHandle, ...]:
        """The boxes the waypoint ghost holds, in the robot's attached order."""
        return tuple(self._held)

    def set_held(self, robot: Robot | None) -> None:
        """The boxes ``robot`` holds (the scene's ``robot.attached``) move with the ghost; None: nothing held."""
        for node in self._held:
            node.remove()
        self._held_robot = robot if robot is not None and robot.attached else None
        attached = self._held_robot.attached if self._held_robot is not None else ()
        self._held_made += 1
        self._held = [
            self._server.scene.add_box(
                f"{self._ghost_root.name}/held_{self._held_made}_{i}",
                color=WAYPOINT_GHOST[:3],
                opacity=WAYPOINT_GHOST[3],
                dimensions=a.box.size,
            )
            for i, a in enumerate(attached)
        ]

    def show_compared(self, frame: StepFrame | None) -> None:
        """Another kept run's step beside the run on show: its paths light teal (each guide's lowest-cost ones
        above MANY_SAMPLES), its best sample thick; None hides them. The nodes are made once and reused."""
        if frame is None:
            if self._compared is not None:
                for node in self._compared:
                    node.visible = False
            return
        if self._compared is None:
            scene = self._server.scene
            light = tuple(int(v) for v in lighten(np.array(COMPARED_COLOR), COMPARED_LIGHTEN))
            self._compared = (
                scene.add_line_segments(
                    "/compared/trajectories", EMPTY, light, thickness=1.5, thickness_units="screen"
                ),
                scene.add_line_segments(
                    "/compared/best", EMPTY, COMPARED_COLOR, thickness=5.0, thickness_units="screen"
                ),
            )
        paths, best = self._compared
        keep = drawn_waypoints(frame.paths.shape[2])
        chosen = shown_samples(frame.cost, False)
        paths.points = polylines(np.take_along_axis(frame.paths, chosen[:, :, None, None], axis=1)[:, :, keep])
        best.points = polylines(frame.paths[frame.best][keep])
        paths.visible = best.visible = True

    def clear(self) -> None:
        if self._root is not None:
            self._root.remove()
            self._root = None
        self._ghost_root.visible = False

    def new_run(self, guides: int, samples: int = 1) -> None:
        """Fresh nodes for a run of ``guides`` guides x ``samples`` samples (thinner paths when there are many)."""
        self.clear()
        self._runs += 1
        self._many = guides * samples > MANY_SAMPLES
        scene = self._server.scene
        # A name other than the last run's, so that nothing of the old run is updated under the new one's
        # name; but only two names, so that viser's buffer for new clients keeps two runs' removals, not all.
        self._root = scene.add_frame(f"/run_{self._runs % 2}", show_axes=False)
        root = self._root.name
        self._control = scene.add_line_segments(
            f"{root}/control_polygons", EMPTY, EMPTY_COLORS, thickness=1.0, thickness_units="screen"
        )
        self._control_points = scene.add_point_cloud(
            f"{root}/control_points", EMPTY[0], EMPTY_COLORS[0], point_size=0.006, point_shape="circle"
        )
        self._paths = scene.add_line_segments(
            f"{root}/trajectories",
            EMPTY,
            EMPTY_COLORS,
            thickness=1.0 if self._many else 2.0,
            thickness_units="screen",
        )
        self._best = scene.add_line_segments(f"{root}/best", EMPTY, BEST_COLOR, thickness=5.0, thickness_units="screen")
        self._focused = scene.add_line_segments(
            f"{root}/focused", EMPTY, FOCUS_COLOR, thickness=6.0, thickness_units="screen", visible=False
        )
        self._arrows = [
            scene.add_line_segments(
                f"{root}/gradients/{g}", EMPTY, guide_color(g), thickness=2.5, thickness_units="screen"
            )
            for g in range(guides)
        ]
        self._tips = [
            scene.add_point_cloud(
                f"{root}/gradients/{g}_tips", EMPTY[0], guide_color(g), point_size=0.01, point_shape="diamond"
            )
            for g in range(guides)
        ]
        self._stitch_root = scene.add_frame(f"{root}/stitching", show_axes=False, visible=False)
        stitch = self._stitch_root.name
        self._windows = scene.add_line_segments(
            f"{stitch}/colliding_windows", EMPTY, WINDOW_COLOR, thickness=8.0, thickness_units="screen"
        )
        self._stitches = scene.add_line_segments(
            f"{stitch}/stitches", EMPTY, STITCH_COLOR, thickness=6.0, thickness_units="screen"
        )
        self._final = scene.add_line_segments(
            f"{stitch}/final", EMPTY, FINAL_COLOR, thickness=9.0, thickness_units="screen"
        )
        self._marker = scene.add_icosphere(f"{stitch}/event", radius=0.025, color=WINDOW_COLOR, visible=False)

    def show_step(
        self,
        frame: StepFrame,
        waypoint: int,
        arrows_on: list[bool],
        arrow_scale: float,
        samples_on: bool,
        focus: tuple[int, int] | None = None,
        ghost: np.ndarray | None = None,
        every: bool = False,
        stitched: bool = False,
    ) -> None:
        """Draw one step, all samples or only ``focus`` (guide, sample) with the others' paths dimmed; the
        ghost robot stands at ``ghost`` (D,), by default at ``waypoint`` of the best trajectory. Arrows are
        drawn for each guide's best and worst sample, or for the focused one; above MANY_SAMPLES samples,
        paths and control polygons for each guide's lowest-cost ones (``every``: all arrows and paths).
        Once ``stitched``, the samples' paths are grey, and with many samples hidden: lines in front of the
        final path hide it, and 224 paths are in front of most of it."""
        if self._root is None:
            return
        g, n, length, _ = frame.control.shape
        guide_rgb = np.array([guide_color(i) for i in range(g)], dtype=np.uint8)
        # Whose control polygons and arrows are drawn: every sample's, or the focused one's.
        guides, samples = (np.arange(g), slice(None)) if focus is None else (np.array([focus[0]]), [focus[1]])
        shown = shown_samples(frame.cost, every)  # (G, K)
        if focus is None:
            control = np.take_along_axis(frame.control, shown[..., None, None], axis=1)
            owners = lighten(np.repeat(guide_rgb, shown.shape[1], axis=0), CONTROL_LIGHTEN)
        else:
            control = frame.control[guides][:, samples]
            owners = np.repeat(guide_rgb[guides], control.shape[1], axis=0)
        samples_on = samples_on and not (stitched and self._many)
        with self._server.atomic():
            self._control.visible = self._control_points.visible = samples_on or focus is not None
            self._paths.visible = samples_on
            if samples_on or focus is not None:
                self._control.points = polylines(control)
                self._control.colors = np.repeat(owners, length - 1, axis=0)[:, None].repeat(2, axis=1)
                self._control_points.points = control.reshape(-1, 3).astype(np.float32)
                self._control_points.colors = np.repeat(owners, length, axis=0)
            if samples_on:
                drawn = frame.paths[:, :, drawn_waypoints(frame.paths.shape[2])]
                drawn = np.take_along_axis(drawn, shown[..., None, None], axis=1)
                self._paths.points = polylines(drawn)
                colors = cost_colors(np.take_along_axis(frame.cost, shown, axis=1), drawn.shape[2] - 1)
                dim = focus is not None or stitched
                self._paths.colors = np.broadcast_to(np.uint8(DIM_COLOR), colors.shape) if dim else colors
            self._best.visible = focus is None
            self._best.points = polylines(frame.paths[frame.best])
            self._focused.visible = focus is not None
            if focus is not None:
                self._focused.points = polylines(frame.paths[focus])
            for i, (arrows, tips) in enumerate(zip(self._arrows, self._tips)):
                on = i < len(arrows_on) and arrows_on[i] and i in guides
                arrows.visible = tips.visible = on
                if on:
                    drawn = samples if focus is not None else arrow_samples(frame.cost[i], every)
                    start = frame.arrow_from[i, drawn].reshape(-1, 3)
                    end = arrow_ends(start, frame.arrow_to[i, drawn].reshape(-1, 3), arrow_scale)
                    arrows.points = np.stack([start, end], axis=1).astype(np.float32)
                    tips.points = end.astype(np.float32)
            self.show_ghost(frame.best_q[waypoint] if ghost is None else ghost)
        self._server.flush()

    def show_ghost(self, joints: np.ndarray) -> None:
        self._ghost.update_cfg(urdf_configuration(self._urdf, joints, self._opening))
        if self._held_robot is not None:
            poses = self._held_robot.held_poses(torch.as_tensor(joints)).cpu().double().numpy()
            for node, pose in zip(self._held, poses):
                node.position, node.wxyz = pose[:3, 3], vtf.SO3.from_matrix(pose[:3, :3]).wxyz
        self._ghost_root.visible = True

    def show_stitching(self, trace: StitchTrace, event: int | None) -> None:
        """Colliding windows, stitches and (once done) the final path; the marker at ``event``."""
        if self._root is None:
            return
        with self._server.atomic():
            self._stitch_root.visible = True
            self._windows.points = np.stack(trace.windows).astype(np.float32) if trace.windows else EMPTY
            self._windows.visible = bool(trace.windows)
            self._stitches.points = np.concatenate([polylines(s) for s in trace.stitches]) if trace.stitches else EMPTY
            self._stitches.visible = bool(trace.stitches)
            if trace.final_hands is not None:
                self._final.points = polylines(trace.final_hands)
            self._final.visible = trace.final_hands is not None
            if event is not None and 0 <= event < len(trace.events):
                self._marker.position = trace.events[event].hand
                self._marker.visible = True
                self.show_ghost(trace.events[event].configuration)
        self._server.flush()
