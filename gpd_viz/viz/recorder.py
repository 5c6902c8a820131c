"""The Rerun sink: the same frames the browser draws, logged to an ``.rrd`` file, a live viewer
(:mod:`gpd_viz.viz.live`), or both.

Timelines: ``diffusion_step`` (T .. 0, one entry per :class:`StepFrame`), ``waypoint``
(the robot moving along the chosen path) and ``stitch_event`` (the stitching records
in order). Entity paths are listed in the README ("Rerun recordings").

The robot is Rerun's own URDF support (``log_file_from_path`` + ``UrdfTree`` joint
transforms). pybullet_data's panda.urdf names its meshes ``package://meshes/...``,
which Rerun's loader cannot resolve (it warns and drops them), so the recorder logs a
copy of the URDF with the mesh paths made absolute.

Each sample also has entities of its own (``world/samples/<guide>/<n>/...``, ``costs/samples/...``),
logged once the run's frames are all in, as columns over the steps: one sample's layers can then be
shown with Rerun's visibility toggles. The blueprint hides them, but for a focused sample, which it
shows in place of the whole batch.

Transform frames: everything but the robot sits in the implicit frames of its entity
path (``tf#/world/...``); the URDF's links are named frames (``panda_link0`` ...) that
form a tree of their own, so one static edge ``tf#/world -> panda_link0`` (the base
stands at the world origin) joins the two, and the 3D view's target frame is
``tf#/world``.
"""

from __future__ import annotations

import re
import sys
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
import rerun.urdf as rru
import torch

from ..costs import Guide
from ..planners import Context
from ..scene import Box, Cylinder, PoseGoal, Scene
from .history import StepFrame, hand_positions
from .live import APPLICATION_ID, Live
from .run_view import BEST_COLOR, FINAL_COLOR, STITCH_COLOR, WINDOW_COLOR, cost_colors, guide_color
from .scene_view import HELD_COLOR, OBSTACLE_COLORS

ROBOT = "world/robot"
ROBOT_JOINTS = "world/robot_joints"  # the joint transforms (frame to frame, by link name)
WORLD_FRAME = "tf#/world"  # the implicit frame of the ``world`` entity
FLUSH_TIMEOUT_S = 10.0  # s: a live viewer that takes longer to receive a run is reported


def sample_entity(guide: Guide, sample: int, root: str = "world/samples") -> str:
    """The entity path of one sample's own layers (``root="costs/samples"``: its cost)."""
    return f"{root}/{entity_name(guide.name)}/{sample}"


def blueprint(guides: tuple[Guide, ...], focus: tuple[int, int] | None = None) -> rrb.Blueprint:
    """The layout for debugging a run: the 3D world at the current ``diffusion_step`` on the left; on the
    right each guide's min and mean cost, the colliding count and the stitching log.

    The 3D view hides the per-sample entities; with ``focus`` (guide, sample) it shows that sample's and
    hides the whole batch's (``world/diffusion``)."""
    plots = [
        rrb.TimeSeriesView(origin=f"/costs/{entity_name(guide.name)}", name=f"cost {guide.name}") for guide in guides
    ]
    hidden, shown = rrb.EntityBehavior(visible=False), rrb.EntityBehavior(visible=True)
    overrides = {"world/samples": hidden}
    if focus is not None:
        overrides.update({"world/diffusion": hidden, sample_entity(guides[focus[0]], focus[1]): shown})
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                origin="/world",
                name="world",
                spatial_information=rrb.SpatialInformation(target_frame=WORLD_FRAME),
                overrides=overrides,
            ),
            rrb.Vertical(
                rrb.Grid(*plots) if len(plots) > 1 else plots[0],
                rrb.TimeSeriesView(origin="/costs/colliding", name="colliding samples (sphere model)"),
                rrb.TextLogView(origin="/stitch", name="stitch events"),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline="diffusion_step", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


def run_name(scene: Scene, planner: str, seed: int) -> str:
    """A run's recording name, as the viewer lists it."""
    return f"{planner} on {scene.name}, seed {seed}"


def resolved_urdf(urdf: Path, folder: Path) -> Path:
    """A copy of ``urdf`` in ``folder`` whose mesh names are absolute paths: relative names (the iiwa's
    ``meshes/link_0.obj``) and ``package://`` names, which in pybullet_data are relative to the URDF's own
    folder, would not be found from the copy."""
    text = urdf.read_text()
    base = urdf.resolve().parent

    def absolute(match: re.Match) -> str:
        name = match.group(1).removeprefix("package://")
        return match.group(0) if "://" in name or Path(name).is_absolute() else f'filename="{base / name}"'

    text = re.sub(r'filename="([^"]+)"', absolute, text)
    copy = folder / urdf.name
    copy.write_text(text)
    return copy


def entity_name(text: str) -> str:
    """A guide or obstacle name as one entity path part."""
    return re.sub(r"[^A-Za-z0-9_.-]", "_", text)


def run_entity(path: str, part: str) -> str:
    """A run's own entity in a recording of several: ``part`` after the path's top
    (``world/diffusion/best`` -> ``world/run_2/diffusion/best``); unchanged for ``part=""``."""
    if not part:
        return path
    top, rest = path.split("/", 1)
    return f"{top}/{part}/{rest}"


@dataclass(frozen=True)
class PairedRun:
    """One run of a recorded pair: its entities go under ``part``, its view is named ``label``."""

    part: str
    label: str
    guides: tuple[Guide, ...]
    frames: list[StepFrame]
    trace: object = None  # its StitchTrace, if stitched


def pair_blueprint(runs: tuple[PairedRun, ...]) -> rrb.Blueprint:
    """Two runs side by side: one 3D view each (the shared world and that run's entities), both on the
    ``diffusion_step`` timeline, and per guide name one plot of both runs' min cost, then both runs'
    colliding counts and the stitching logs."""
    views = []
    for run in runs:
        hidden = [f"- /world/{other.part}/**" for other in runs if other is not run]
        views.append(
            rrb.Spatial3DView(
                origin="/world",
                name=run.label,
                contents=["+ /world/**", *hidden, f"- /world/{run.part}/samples/**"],
                spatial_information=rrb.SpatialInformation(target_frame=WORLD_FRAME),
            )
        )
    names = list(dict.fromkeys(entity_name(guide.name) for run in runs for guide in run.guides))
    plots = [
        rrb.TimeSeriesView(name=f"min cost {name}", contents=[f"+ /costs/{run.part}/{name}/min" for run in runs])
        for name in names
    ]
    return rrb.Blueprint(
        rrb.Horizontal(
            *views,
            rrb.Vertical(
                rrb.Grid(*plots) if len(plots) > 1 else plots[0],
                rrb.TimeSeriesView(
                    name="colliding samples (sphere model)",
                    contents=[f"+ /costs/{run.part}/colliding" for run in runs],
                ),
                rrb.TextLogView(origin="/stitch", name="stitch events"),
            ),
            column_shares=[2, 2, 1.5],
        ),
        rrb.TimePanel(timeline="diffusion_step", state="collapsed"),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
    )


class Recorder:
    """One run's recording, to a file and/or a viewer; call the ``log_*`` methods, then :meth:`close`.

    ``focus``: a (guide, sample) the blueprint shows alone."""

    def __init__(
        self,
        path: Path | None,
        context: Context,
        guides: tuple[Guide, ...],
        *,
        live: Live | None = None,
        name: str | None = None,
        focus: tuple[int, int] | None = None,
        layout: rrb.Blueprint | None = None,
    ):
        """Logs to the file ``path`` and/or the ``live`` viewer, if it is there (then :attr:`streaming`): one
        recording stream, the same entities and blueprint on every sink; ``name`` names it in the viewer;
        ``layout`` replaces the one-run blueprint (a pair's, :func:`pair_blueprint`)."""
        self.path = None if path is None else Path(path)
        viewer = live.sink() if live is not None else None
        self.streaming = viewer is not None  # until the viewer is found gone
        self._live = live if viewer is not None else None
        sinks = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(self.path))
        if viewer is not None:
            sinks.append(viewer)
        self._context, self._guides = context, guides
        self._run_part, self._robot_follows = "", True  # a single run: its entities at the top (select_run)
        # A recording id of its own: by default every stream of a process shares one, and a viewer merges them.
        self._rec = rr.RecordingStream(APPLICATION_ID, recording_id=uuid.uuid4())
        self._rec.set_sinks(*sinks)
        if name is not None:
            self._rec.send_recording_name(name)
        self._rec.send_blueprint(layout if layout is not None else blueprint(guides, focus))
        self._tmp = tempfile.TemporaryDirectory(prefix="gpd_viz_urdf_")
        self._log_world(context.scene)

    def select_run(self, guides: tuple[Guide, ...], part: str, robot_follows: bool) -> None:
        """Log the next run of a pair: its ``guides``, its entities under ``part`` (:func:`run_entity`), and
        whether the robot moves along its plan (one robot, so one run of the pair)."""
        self._guides, self._run_part, self._robot_follows = guides, part, robot_follows

    def _own(self, path: str) -> str:
        return run_entity(path, self._run_part)

    # ------------------------------------------------------------------ static world

    def _log_world(self, scene: Scene) -> None:
        rec = self._rec
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        for index, obstacle in enumerate(scene.obstacles):
            path = f"world/obstacles/{index}_{entity_name(obstacle.name)}"
            pose = dict(
                centers=[obstacle.position],
                quaternions=[rr.Quaternion(xyzw=obstacle.quaternion_xyzw)],
                colors=[OBSTACLE_COLORS[type(obstacle)]],
                fill_mode="solid",
            )
            if isinstance(obstacle, Box):
                rec.log(path, rr.Boxes3D(half_sizes=[np.asarray(obstacle.size) / 2], **pose), static=True)
            elif isinstance(obstacle, Cylinder):  # centred, axis along local z, as in the scene
                rec.log(path, rr.Cylinders3D(lengths=[obstacle.height], radii=[obstacle.radius], **pose), static=True)
            else:
                rec.log(path, rr.Ellipsoids3D(half_sizes=[[obstacle.radius] * 3], **pose), static=True)
        urdf = resolved_urdf(Path(self._context.robot.urdf), Path(self._tmp.name))
        # The loader, not UrdfTree.log_urdf_to_recording, which escapes the prefix's slash (one entity
        # "world/robot" under the root). The loader logs the fixed joints on /tf_static.
        rec.log_file_from_path(urdf, entity_path_prefix=ROBOT, static=True)
        self._urdf = rru.UrdfTree.from_file_path(urdf)  # for the joints' transforms only
        rec.log(ROBOT, rr.Transform3D(parent_frame=WORLD_FRAME, child_frame=self._urdf.root_link().name), static=True)
        goal = hand_positions(self._context, torch.as_tensor(self._context.goal))
        if isinstance(scene.goal, PoseGoal):
            goal = np.asarray(scene.goal.position)
        rec.log("world/goal", rr.Points3D([goal], radii=[0.02], colors=[FINAL_COLOR], labels=["goal"]), static=True)
        for index, attached in enumerate(self._context.robot.attached):
            rec.log(
                self._held_path(index),
                rr.Boxes3D(half_sizes=[np.asarray(attached.box.size) / 2], colors=[HELD_COLOR], fill_mode="solid"),
                static=True,
            )
        rec.set_time("diffusion_step", sequence=0)
        self._log_robot(self._context.start[None])  # the arm at the start while the samples are denoised

    def _held_path(self, index: int) -> str:
        return f"world/held/{index}_{entity_name(self._context.robot.attached[index].box.name)}"

    def _log_robot(self, path: np.ndarray, timeline: str | None = None) -> None:
        """The arm's joint transforms and the held boxes' poses: (K, 7) configurations, as columns on
        ``timeline`` (or at the current time)."""
        held = self._context.robot.held_poses(torch.as_tensor(path)).cpu().double().numpy()  # (K, A, 4, 4)
        for index in range(held.shape[1]):
            translation, rotation = held[:, index, :3, 3], held[:, index, :3, :3]
            if timeline is None:
                self._rec.log(self._held_path(index), rr.Transform3D(translation=translation[0], mat3x3=rotation[0]))
            else:
                self._rec.send_columns(
                    self._held_path(index),
                    indexes=[rr.TimeColumn(timeline, sequence=np.arange(len(path)))],
                    columns=rr.Transform3D.columns(translation=translation, mat3x3=rotation),
                )
        opening = self._context.scene.robot.finger_opening
        robot = self._context.robot
        values = {name: path[:, i] for i, name in enumerate(robot.joint_names)}
        values.update({name: np.full(len(path), opening) for name in robot.chain.fingers})
        # Unclamped: a sample outside the limits is shown where the sampler put it (the verdict says it is out).
        for name, joint_values in values.items():
            joint = self._urdf.get_joint_by_name(name)
            if timeline is None:
                self._rec.log(ROBOT_JOINTS, joint.compute_transform(float(joint_values[0]), clamp=False))
            else:
                self._rec.send_columns(
                    ROBOT_JOINTS,
                    indexes=[rr.TimeColumn(timeline, sequence=np.arange(len(path)))],
                    columns=joint.compute_transform_columns(joint_values.tolist(), clamp=False),
                )

    # ------------------------------------------------------------------ per step

    def log_step(self, frame: StepFrame) -> None:
        rec = self._rec
        rec.set_time("diffusion_step", sequence=frame.t)
        g, n, _, _ = frame.control.shape
        for i, guide in enumerate(self._guides[:g]):
            name = entity_name(guide.name)
            rec.log(
                self._own(f"world/diffusion/control_points/{name}"),
                rr.LineStrips3D(frame.control[i], colors=[guide_color(i)] * n, radii=[0.002] * n),
            )
            start = frame.arrow_from[i].reshape(-1, 3)
            rec.log(
                self._own(f"world/diffusion/gradients/{name}"),
                rr.Arrows3D(
                    origins=start,
                    vectors=frame.arrow_to[i].reshape(-1, 3) - start,
                    colors=[guide_color(i)] * len(start),
                ),
            )
            rec.log(self._own(f"costs/{name}/min"), rr.Scalars(float(frame.cost_min[i])))
            rec.log(self._own(f"costs/{name}/mean"), rr.Scalars(float(frame.cost_mean[i])))
        colours = cost_colors(frame.cost, 1)[:, 0]  # one colour per sample
        rec.log(
            self._own("world/diffusion/trajectories"),
            rr.LineStrips3D(frame.paths.reshape(g * n, -1, 3), colors=colours, radii=[0.003] * (g * n)),
        )
        best = rr.LineStrips3D([frame.paths[frame.best]], colors=[BEST_COLOR], radii=[0.008])
        rec.log(self._own("world/diffusion/best"), best)
        rec.log(self._own("costs/colliding"), rr.Scalars(float(frame.colliding.sum())))

    def log_samples(self, frames: list[StepFrame]) -> None:
        """Each sample's control polygon, hand path and gradient arrows, and its cost, at every step of
        ``frames``: one column per entity (a log call per sample and step would take seconds)."""
        steps = [rr.TimeColumn("diffusion_step", sequence=[f.t for f in frames])]
        k = len(frames)
        control = np.stack([f.control for f in frames], axis=2)  # (G, N, K, L, 3)
        paths = np.stack([f.paths for f in frames], axis=2)  # (G, N, K, H, 3)
        starts = np.stack([f.arrow_from for f in frames], axis=2)  # (G, N, K, A, 3)
        vectors = np.stack([f.arrow_to for f in frames], axis=2) - starts
        cost = np.stack([f.cost for f in frames], axis=2)  # (G, N, K)
        path_colors = np.stack([cost_colors(f.cost, 1)[:, 0] for f in frames], axis=1)  # (G * N, K, 3)
        g, n, _, arrows, _ = starts.shape
        for i, guide in enumerate(self._guides[:g]):
            for j in range(n):
                entity = self._own(sample_entity(guide, j))
                self._rec.send_columns(
                    f"{entity}/control_points",
                    indexes=steps,
                    columns=rr.LineStrips3D.columns(
                        strips=list(control[i, j]), colors=[guide_color(i)] * k, radii=[0.002] * k
                    ).partition([1] * k),
                )
                self._rec.send_columns(
                    f"{entity}/trajectory",
                    indexes=steps,
                    columns=rr.LineStrips3D.columns(
                        strips=list(paths[i, j]), colors=path_colors[i * n + j], radii=[0.003] * k
                    ).partition([1] * k),
                )
                self._rec.send_columns(
                    f"{entity}/gradients",
                    indexes=steps,
                    columns=rr.Arrows3D.columns(
                        origins=starts[i, j].reshape(-1, 3),
                        vectors=vectors[i, j].reshape(-1, 3),
                        colors=[guide_color(i)] * (k * arrows),
                    ).partition([arrows] * k),
                )
                self._rec.send_columns(
                    self._own(sample_entity(guide, j, "costs/samples")),
                    indexes=steps,
                    columns=rr.Scalars.columns(scalars=cost[i, j]),
                )

    # ------------------------------------------------------------------ stitching and the plan

    def log_stitching(self, trace) -> None:
        """A finished :class:`~gpd_viz.viz.stitch_trace.StitchTrace`: windows, stitches, final path, events."""
        rec = self._rec
        rec.reset_time()
        if trace.windows:
            rec.log(
                self._own("world/stitch/colliding_windows"),
                rr.LineStrips3D(trace.windows, colors=[WINDOW_COLOR] * len(trace.windows), radii=[0.01]),
                static=True,
            )
        rec.log(
            self._own("world/stitch/segments"),
            rr.LineStrips3D(trace.stitches, colors=[STITCH_COLOR] * len(trace.stitches), radii=[0.008]),
            static=True,
        )
        if trace.final_hands is not None:
            rec.log(
                self._own("world/stitch/final"),
                rr.LineStrips3D([trace.final_hands], colors=[FINAL_COLOR], radii=[0.008]),
                static=True,
            )
        # The events also carry diffusion_step 0 (the samples they start from), so the log view lists
        # them on the timeline the world follows.
        rec.set_time("diffusion_step", sequence=0)
        for index, event in enumerate(trace.events):
            rec.set_time("stitch_event", sequence=index)
            rec.log(self._own("stitch/events"), rr.TextLog(event.text))
        rec.reset_time()

    def log_plan(self, path: np.ndarray) -> None:
        """The chosen path (K, 7): the robot along the ``waypoint`` timeline, and its hand path."""
        self._rec.reset_time()
        hands = hand_positions(self._context, torch.as_tensor(path))
        plan = rr.LineStrips3D([hands], colors=[FINAL_COLOR], radii=[0.005])
        self._rec.log(self._own("world/plan"), plan, static=True)
        if self._robot_follows:
            self._log_robot(path, "waypoint")

    def log_outcome(self, last: StepFrame, trace=None) -> None:
        """The stitching, if it ran, and the plan: the stitched path, else the last step's best sample."""
        if trace is not None and trace.result is not None:
            self.log_stitching(trace)
        self.log_plan(trace.final if trace is not None and trace.final is not None else last.best_q)

    def flush(self) -> None:
        """Hand everything logged so far to the sinks. A viewer that went away (or is stuck) is said on
        stderr, once, not raised: the run goes on, and the file still gets all of it."""
        if self._live is None:
            self._rec.flush()
            return
        try:
            self._rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
            problem = self._live.unreachable()  # a severed connection does not always fail the flush
        except RuntimeError as e:
            problem = str(e)
        if problem is not None and self.streaming:
            self.streaming = False
            print(
                f"gpd_viz: streaming to Rerun at {self._live.url}: {problem}; the viewer missed part of this run, "
                "which goes on without it",
                file=sys.stderr,
                flush=True,
            )

    def close(self) -> None:
        self.flush()
        self._rec.disconnect()
        self._tmp.cleanup()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def write_recording(
    path: Path,
    context: Context,
    guides: tuple[Guide, ...],
    frames: list[StepFrame],
    *,
    trace=None,
    focus: tuple[int, int] | None = None,
) -> Path:
    """A recording of a kept run (and its stitching, if any), shown with ``focus`` alone — the app's Save
    button."""
    with Recorder(path, context, guides, focus=focus) as recorder:
        for frame in frames:
            recorder.log_step(frame)
        recorder.log_samples(frames)
        recorder.log_outcome(frames[-1], trace)
    return recorder.path


def write_pair(path: Path, context: Context, runs: tuple[PairedRun, ...]) -> Path:
    """One recording of two (or more) kept runs of the same problem, side by side in Rerun
    (:func:`pair_blueprint`); the robot moves along the first run's plan. The app's Save with a run in
    *Compare with*."""
    with Recorder(path, context, runs[0].guides, layout=pair_blueprint(runs)) as recorder:
        for index, run in enumerate(runs):
            recorder.select_run(run.guides, run.part, robot_follows=index == 0)
            for frame in run.frames:
                recorder.log_step(frame)
            recorder.log_samples(run.frames)
            recorder.log_outcome(run.frames[-1], run.trace)
    return recorder.path
