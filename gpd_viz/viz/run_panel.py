"""Running the planner from the browser: the run panel's buttons, the kept history, the drawing.

Threads: one :class:`~gpd_viz.viz.draw_loop.DrawLoop` (``gpd-draw``) makes every scene and
GUI update, and it alone sets the run state (context, worker, history, stitch trace, the
exact verdict). viser's callbacks post commands to it and return at once; the planner's
streams run on a :class:`~gpd_viz.viz.runner.Worker`, which computes (drawing frames, the
exact verdict; it logs the live Rerun recording of ``--rerun-connect`` / ``--rerun-serve``) and
posts what it found. A worker's posts name their run, so those of a run
that has been replaced are dropped. While a run streams, the loop draws at most every
:data:`LIVE_DRAW_INTERVAL` and only the newest step; **Play** is an animation of the loop.
A focused sample's exact verdict is computed by a :class:`~gpd_viz.viz.focus.PathJudge`, which
posts it to the loop too.
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import viser

from ..collision import Verdict
from ..costs import PRESETS, Guide
from ..planners import PLANNERS, Context, Options, diffusion_steps, stitch_candidates, stitch_stream
from ..stitching import StitchResult
from ..validity import paths_pass
from .compare import KeptRun, RunShelf, compare_readout, other_step, run_label
from .controls import Controls, bounded
from .draw_loop import DrawLoop
from .focus import NUMBER, PathJudge, focus_readout, pick
from .history import RunHistory, StepFrame
from .live import Live
from .memory import give_back_freed_memory
from .recorder import PairedRun, Recorder, entity_name, run_name, write_pair, write_recording
from .run_view import RunView
from .runner import Worker
from .saving import SaveRefused, recording_path
from .scene_view import PreparedScene, SceneView, urdf_configuration
from .stitch_trace import StitchTrace, counted

PLAY_SECONDS = 4.0  # an animation of the chosen trajectory, whatever its number of waypoints
PLAY_HOLD_SECONDS = 1.0  # at the end of the path, before the robot goes back to the start

NO_COMPARISON = "Finish two runs on this scene to compare them."
PICK_COMPARISON = "Pick an earlier run in **Compare with** to draw it beside this one."

# s: during a run, at most one draw per this interval (every step is kept; the newest is drawn).
LIVE_DRAW_INTERVAL = 0.2


def _say(text: str) -> None:
    print(f"gpd_viz: {text}", file=sys.stderr, flush=True)


class RunPanel:
    def __init__(
        self,
        server: viser.ViserServer,
        scene_view: SceneView,
        prepared: PreparedScene,
        options: Options,
        steps: int,
        planner: str = "gpd",
        live: Live | None = None,
        recordings_dir: Path = Path("recordings"),
    ):
        self._server, self._scene_view = server, scene_view
        self.recordings_dir = recordings_dir  # Save writes only here (:mod:`gpd_viz.viz.saving`)
        self._options = options
        self._live = live
        self._recorder: Recorder | None = None  # the run on show, streaming to the live viewer
        self._lock = threading.Lock()  # other threads read the run state below; only the loop sets it
        self._prepared = prepared
        self._context = None
        self._problem: str | None = None
        self._worker: Worker | None = None
        self._frames: threading.Thread | None = None  # makes the frames a live run did not draw
        self._busy: str | None = None  # what the worker does: "run", "check" (pybullet on a run) or "stitch"
        self._stitch_waiting = False  # Stitch was pressed during the check: it starts once the verdict is in
        self._runs = 0  # runs started since the app started: the messages number them
        self._history: RunHistory | None = None
        self._shelf = RunShelf()  # finished runs on this scene, for Compare with
        self._trace: StitchTrace | None = None
        self._exact: np.ndarray | None = None  # (G, N) bool: pybullet passes the run's final samples
        self._run_options = options
        self._plotted = 0  # steps in the cost plot
        self._judge: PathJudge | None = None
        self._verdicts: dict[tuple[int, int], Verdict | None] = {}  # focused final samples: None while checked
        self._focus: tuple[int, int] | None = None  # the sample drawn last
        self._focus_jump: tuple[int, int] | None = None  # newly focused: Waypoint goes to its collision, once
        self._focus_plotted: tuple | None = None  # (steps, sample) in the focus plot
        self.controls = c = Controls(
            server,
            steps=steps,
            planner=planner,
            samples=options.samples,
            seed=options.seed,
            initial_steps=options.steps or steps,
            late_updates=options.late_updates,
            refine_steps=options.refine_steps,
            recordings_dir=str(recordings_dir),
        )
        self._run_view = RunView(server, prepared.urdf, prepared.scene.robot.finger_opening)
        self.loop = DrawLoop(self.draw, throttle=lambda: self._busy == "run", interval=LIVE_DRAW_INTERVAL)
        self.set_scene(prepared)
        post = self.loop.post
        c.planner.on_update(lambda _: post(lambda: c.set_guides(self._preset())))
        c.run.on_click(lambda _: post(lambda: self._run(step_only=False)))
        c.step.on_click(lambda _: post(lambda: self._run(step_only=True)))
        c.stitch.on_click(lambda _: post(self._stitch))
        c.play.on_click(lambda _: post(self._play))
        c.save.on_click(lambda _: post(self._save))
        c.download.on_click(lambda event: post(lambda: self._download(event.client)))
        redrawn = (c.step_slider, c.waypoint, c.samples_on, c.arrow_scale, c.every, c.event, c.focus, c.compare)
        for widget in (*redrawn, c.focus_sample):
            widget.on_update(lambda _: self.loop.want())
        c.focus_sample.on_update(lambda _: post(lambda: setattr(c.focus, "value", NUMBER)))  # a number picks

    # ------------------------------------------------------------------ state, for any thread

    @property
    def history(self) -> RunHistory | None:
        """The run on show (the one running, or the last one)."""
        with self._lock:
            return self._history

    @property
    def problem(self) -> str | None:
        """Why the current scene cannot be planned, or None."""
        with self._lock:
            return self._problem

    @property
    def exact(self) -> np.ndarray | None:
        """(G, N) bool: which final samples of the run on show pybullet passes; None until checked."""
        with self._lock:
            return self._exact

    @property
    def run_options(self) -> Options:
        """The options of the run on show (before any run: the app's)."""
        with self._lock:
            return self._run_options

    @property
    def focus(self) -> tuple[int, int] | None:
        """The (guide, sample) drawn alone, or None while all samples are on show."""
        with self._lock:
            return self._focus

    @property
    def run_view(self) -> RunView:
        return self._run_view

    @property
    def playing(self) -> bool:
        return self.loop.animating

    # The buttons, for callers other than the buttons (tools, tests): each returns once the loop has
    # done it (started the run, the stitching, the animation).

    def set_scene(self, prepared: PreparedScene) -> None:
        """A new scene: stop the animation, stop and forget the old run, take the new problem's context."""
        self.loop.call(lambda: self._set_scene(prepared))

    def run(self, step_only: bool) -> None:
        """Run (stream all steps) or Step (one step; the first Step starts a paused run)."""
        self.loop.call(lambda: self._run(step_only))

    def stitch(self) -> None:
        self.loop.call(self._stitch)

    def play(self) -> None:
        self.loop.call(self._play)

    def save(self) -> None:
        self.loop.call(self._save)

    def close(self) -> None:
        """Stop the run or the stitching and the frames made behind a run, and wait for them, and for the
        recording to close: a process that ends while torch computes on another thread is aborted."""
        self.loop.call(self._close)
        frames = self._frames
        if frames is not None:
            frames.join(timeout=60)

    def chosen_path(self) -> np.ndarray | None:
        """The stitched path if there is one, else the best sample of the step on show."""
        with self._lock:
            if self._trace is not None and self._trace.final is not None:
                return self._trace.final
            frame = self._history.frame_at(int(self.controls.step_slider.value)) if self._history else None
            return frame.best_q if frame is not None else None

    # ------------------------------------------------------------------ scene (on the loop)

    def _set_scene(self, prepared: PreparedScene) -> None:
        self.loop.stop_animation()
        self._stop_worker()
        self._close_recording()
        with self._lock:
            if self._context is not None and self._context is not prepared.context:
                self._context.close()
            self._history, self._trace, self._exact, self._focus = None, None, None, None
            self._prepared, self._context, self._problem = prepared, prepared.context, prepared.problem
        self._shelf.clear()  # their paths are another problem's
        self.controls.set_compare_choices(self._shelf.labels(None))
        self._run_view.show_compared(None)
        self.controls.compare_text.content = NO_COMPARISON
        if self._judge is not None:
            self._judge.close()
        self._judge = PathJudge(prepared.scene, prepared.context.robot) if prepared.context is not None else None
        self._run_view.clear()
        self._run_view.set_robot(prepared.urdf, prepared.scene.robot.finger_opening)
        if prepared.context is not None:
            self._run_view.set_held(prepared.context.robot)
            self._message("")
        else:
            self._run_view.set_held(None)
            _say(f"{prepared.scene.name}: cannot plan: {prepared.problem}")
            self._message(f"**Cannot plan this scene:** {prepared.problem}")
        self.controls.readout.content = "No run yet: press **Run** or **Step**."
        self.controls.focus_text.content = ""
        self.controls.plot_focus(None)
        # a plain file name: Save writes it inside the recordings folder
        self.controls.record_path.value = f"{entity_name(Path(prepared.scene.source or 'scene').stem)}.rrd"

    def _close(self) -> None:
        self.loop.stop_animation()
        self._stop_worker()
        self._close_recording(wait=True)
        with self._lock:
            self._history, self._trace = None, None  # _make_frames stops at its next frame
        if self._judge is not None:
            self._judge.close()

    def _stop_worker(self) -> None:
        if self._worker is not None:
            self._worker.cancel()
            self._worker.join(timeout=60)  # at most one planner step, or the exact check of one run
            self._worker = None
        self._busy, self._stitch_waiting = None, False

    def _close_recording(self, wait: bool = False) -> None:
        # Off the loop unless waited for: closing waits seconds for a viewer that went away.
        if self._recorder is not None:
            if wait:
                self._recorder.close()
            else:
                threading.Thread(target=self._recorder.close, daemon=True, name="gpd-rerun-close").start()
            self._recorder = None

    # ------------------------------------------------------------------ run, step (on the loop)

    def _preset(self) -> tuple[Guide, ...]:
        return PRESETS[PLANNERS[self.controls.planner.value].preset]

    def _run(self, step_only: bool) -> None:
        if self._busy == "run":
            if step_only:
                self._worker.allow()
            else:
                self._worker.run_free()
            return
        self._start_run(free=not step_only)

    def _start_run(self, free: bool) -> None:
        c = self.controls
        context = self._context
        if context is None:
            self._message(f"**Cannot plan this scene:** {self._problem}")
            return
        guides = c.guides()
        if not guides:
            self._message("**Tick at least one guide.**")
            return
        self._stop_worker()
        self._close_recording()
        name = c.planner.value
        options = dataclasses.replace(
            self._options,
            samples=bounded(c.samples),
            seed=int(c.seed.value),
            scale=float(c.scale.value),
            steps=bounded(c.steps),
            late_updates=bounded(c.late_updates),
            refine_steps=bounded(c.refine_steps),
        )
        c.step_slider.max = options.steps  # the slider scrubs this run's T + 1 records
        self._runs += 1
        history = RunHistory(name, guides, options.samples, options.seed, context, number=self._runs)
        recorder = None
        if self._live is not None:
            recorder = Recorder(
                None, context, guides, live=self._live, name=run_name(context.scene, name, options.seed)
            )
            if not recorder.streaming:  # no viewer there, as said on stderr: this run goes on without
                recorder.close()
                recorder = None
        self._recorder = recorder
        with self._lock:
            self._run_options = options
            self._history, self._trace, self._exact = history, None, None
        self._plotted = 0
        self._verdicts, self._focus_jump, self._focus_plotted = {}, None, None
        c.focus_sample.max = len(guides) * options.samples - 1
        self._run_view.new_run(len(guides), options.samples)
        c.set_compare_choices(self._shelf.labels(history))
        c.set_run_guides(guides, self.loop.want)
        c.set_events(0)
        c.event_text.content = "Press **Stitch** after a run."
        self._message(f"Running **{name}** (run {self._runs}): {len(guides)} guide(s) x {options.samples} samples...")
        started = time.perf_counter()
        worker: Worker

        def on_step(step) -> None:  # on the worker
            history.append(step)
            if recorder is not None:  # streaming to Rerun: every step's frame
                recorder.log_step(history.frame_at(step.t))
            if step.t == 0:  # only the stream's return is left: no further Step needed for it
                worker.run_free()
            self.loop.post(lambda: self._follow(history, step.t), key="follow")

        def on_done(_) -> None:  # on the worker: the exact verdict, once per run, off the loop
            run_s = time.perf_counter() - started
            # Said before pybullet's check, which takes as long as a short run: scrubbing needs no verdict.
            self.loop.post(lambda: self._run_done(history, run_s))
            final = history.steps[-1].q
            passed = paths_pass(context.exact, final.flatten(0, 1).double().cpu().numpy()).reshape(final.shape[:2])
            check_s = time.perf_counter() - started - run_s
            if recorder is not None:  # the plan until Stitch: the best final sample, as Save writes it
                recorder.log_outcome(history.frame_at(0))
            kept = KeptRun(history, options, passed, run_s)
            self.loop.post(lambda: self._run_checked(kept, context, check_s))
            if recorder is not None:
                recorder.log_samples(history.frames)  # the per-sample entities, once per run, as Save writes them
                recorder.flush()  # says now if the viewer went away during the run
            give_back_freed_memory()  # the run's scratch, and the run before it, which this one replaced
            self._frames = threading.Thread(target=self._make_frames, args=(history,), daemon=True, name="gpd-frames")
            self._frames.start()

        worker = Worker(
            lambda: diffusion_steps(PLANNERS[name], context, options, guides),
            on_step,
            on_done,
            self._on_error("Run", history),
            free=free,
        )
        self._worker, self._busy = worker.start(), "run"
        if not free:
            worker.allow()

    def _make_frames(self, history: RunHistory) -> None:
        """Make the frames that the live run did not draw, newest first, so that scrubbing back finds them
        made; stops once another run replaces this one."""
        for t in range(len(history)):
            if history is not self._history:
                return
            history.frame_at(t)

    def _follow(self, history: RunHistory, t: int) -> None:
        """Show the newest step of the run that is streaming."""
        if history is self._history:
            self.controls.step_slider.value = t
            self.loop.want()

    def _run_done(self, history: RunHistory, run_s: float) -> None:
        """The planner has finished: the run can be scrubbed; pybullet's check of its final samples follows."""
        if history is not self._history:
            return
        self._busy = "check"
        self._message(f"{self._run_summary(history, run_s)}; pybullet's exact check of the final samples is running.")
        self.loop.want()

    def _run_checked(self, kept: KeptRun, context: Context, check_s: float) -> None:
        """pybullet's verdict is in: the run is kept for comparison, and said, if it is still on show."""
        if context is not self._context:  # another scene since: its runs are forgotten
            return
        self._shelf.add(kept)  # also when Run was pressed again before the verdict came
        self.controls.set_compare_choices(self._shelf.labels(self._history))
        history, passed, run_s = kept.history, kept.exact, kept.run_s
        if history is not self._history:
            return
        with self._lock:
            self._exact = passed
        self._busy = None
        self._message(
            f"{self._run_summary(history, run_s)}; **{int(passed.sum())} of {passed.size} pass pybullet** (exact "
            f"check along the path, {check_s:.1f} s). **Stitch** next, or scrub the steps."
        )
        self.loop.want()
        if self._stitch_waiting:
            self._stitch_waiting = False
            self._stitch()

    @staticmethod
    def _run_summary(history: RunHistory, run_s: float) -> str:
        colliding = history.steps[-1].colliding.cpu().numpy()
        return (
            f"**{history.planner}** (run {history.number}) done in {run_s:.1f} s: {int((~colliding).sum())} of "
            f"{colliding.size} samples collision-free (sphere model)"
        )

    def _on_error(self, what: str, owner: object):
        def on_error(text: str) -> None:  # on the worker
            _say(f"{what.lower()} failed: {text}")
            self.loop.post(lambda: self._failed(what, owner, text))

        return on_error

    def _failed(self, what: str, owner: object, text: str) -> None:
        if owner is self._history or owner is self._trace:
            self._busy, self._stitch_waiting = None, False
            self._message(f"**{what} failed:** {text}")

    # ------------------------------------------------------------------ stitch (on the loop)

    def _stitch(self) -> None:
        history = self._history
        if history is None or not history.finished:
            self._message("**Stitch** needs a finished run: press **Run** first.")
            return
        if self._busy == "check":
            self._stitch_waiting = True
            self._message("**Stitch** starts once pybullet's check of the final samples is done.")
            return
        if self._busy is not None:
            self._message(f"Busy: wait for the current {'run' if self._busy == 'run' else 'stitching'} to finish.")
            return
        context, options = self._context, self._run_options
        candidates, final = stitch_candidates(history.steps)
        trace = StitchTrace(context, candidates.double().cpu().numpy())
        with self._lock:
            self._trace = trace
        self._message(f"Stitching {len(candidates)} candidates...")
        # Candidates come step by step, the final step's G x N samples last.
        first_final = len(candidates) - int(final.sum())

        def on_record(record) -> None:  # on the worker
            self.loop.post(lambda: self._stitch_record(trace, record))

        def on_done(result: StitchResult) -> None:  # on the worker
            self.loop.post(lambda: self._stitch_done(trace, result, history, first_final))

        self._worker, self._busy = (
            Worker(
                lambda: stitch_stream(context, candidates, options, final),
                on_record,
                on_done,
                self._on_error("Stitching", trace),
            ).start(),
            "stitch",
        )

    def _stitch_record(self, trace: StitchTrace, record) -> None:
        if trace is not self._trace:
            return
        events = len(trace.events)
        trace.add(record)
        if len(trace.events) != events:
            self.controls.set_events(len(trace.events))
            self.loop.want()

    def _stitch_done(self, trace: StitchTrace, result: StitchResult, history: RunHistory, first_final: int) -> None:
        if trace is not self._trace:
            return
        self._busy = None
        trace.finish(result)
        if self._recorder is not None:
            self._recorder.log_outcome(history.frame_at(0), trace)
        self.controls.set_events(len(trace.events))
        self.controls.event.value = len(trace.events) - 1
        self._message(
            f"{stitch_verdict(result, history, first_final)}. Step through the events below; **Play** "
            f"animates the {'path' if result.success else 'best sample'}."
        )
        self.loop.want()

    # ------------------------------------------------------------------ play, save (on the loop)

    def _play(self) -> None:
        if self.loop.animating:
            return
        path = self.chosen_path()
        if path is None:
            self._message("Nothing to play yet: press **Run** first.")
            return
        self.loop.animate(self._animation(path))

    def _animation(self, path: np.ndarray) -> Iterator[float]:
        """The robot along ``path``, then back at the start; a scene switch stops it between frames."""
        robot, urdf = self._scene_view.robot, self._prepared.urdf
        opening = self._prepared.scene.robot.finger_opening
        frames = np.linspace(0, len(path) - 1, min(len(path), 80)).round().astype(int)
        for k in frames:
            robot.update_cfg(urdf_configuration(urdf, path[k], opening))
            yield PLAY_SECONDS / len(frames)
        yield PLAY_HOLD_SECONDS
        robot.update_cfg(urdf_configuration(urdf, self._prepared.scene.start, opening))

    def _kept_run_writer(self, verb: str) -> Callable[[Path], Path] | None:
        """A function writing the run on show (as it is now, focus included) to a path and returning the path,
        or None, with a message, when there is no run to ``verb``."""
        history, trace, context, focus = self._history, self._trace, self._context, self._focus
        if history is None or len(history) == 0:
            self._message(f"Nothing to {verb} yet: press **Run** first.")
            return None
        return lambda path: write_recording(path, context, history.guides, history.frames, trace=trace, focus=focus)

    def _save(self) -> None:
        write_to = self._kept_run_writer("save")
        if write_to is None:
            return
        try:
            path = recording_path(self.recordings_dir, self.controls.record_path.value, self.controls.overwrite.value)
        except SaveRefused as e:
            self._message(f"**Saving refused:** {e}")
            return
        history, context = self._history, self._context
        other = self._shelf.get(self.controls.compare.value)  # the compared run is saved beside it
        if other is not None and other.history is not history:
            try:
                pair_path = recording_path(
                    self.recordings_dir, f"{path.stem}_vs_run{other.history.number}", self.controls.overwrite.value
                )
            except SaveRefused as e:
                self._message(f"**Saving refused:** {e}")
                return
        else:
            other = pair_path = None
        trace, options = self._trace, self._run_options

        def write() -> None:  # a file takes seconds: off the loop, which only gets the verdict
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                written = [write_to(path)]
                if other is not None:
                    runs = (
                        PairedRun(
                            f"run_{history.number}", run_label(history, options), history.guides, history.frames, trace
                        ),
                        PairedRun(
                            f"run_{other.history.number}", other.label, other.history.guides, other.history.frames
                        ),
                    )
                    written.append(write_pair(pair_path, context, runs))
            except (OSError, ValueError) as e:
                _say(f"saving failed: {e}")
                text = f"**Saving failed:** {e}"  # the name e is gone by the time the loop runs the command
                self.loop.post(lambda: self._message(text))
                return
            _say(f"saved recording{'s' if other else ''} {' and '.join(map(str, written))}")
            if other is None:
                text = f"Saved `{written[0]}` ({len(history)} steps). Open it with `rerun {written[0]}`."
            else:
                text = (
                    f"Saved run {history.number} as `{written[0]}`, and the pair, run {history.number} beside run "
                    f"{other.history.number}, as `{written[1]}`. `rerun {written[1]}` shows the two side by side."
                )
            self.loop.post(lambda: self._message(text))

        threading.Thread(target=write, daemon=True, name="gpd-save").start()

    def _download(self, client: viser.ClientHandle) -> None:
        """The recording Save would write, sent to the browser that asked: nothing stays on the server's disk."""
        write_to = self._kept_run_writer("download")
        if write_to is None:
            return
        history = self._history
        label = f"{self._prepared.scene.name}_{history.planner}_seed{history.seed}"

        def send() -> None:
            try:
                with tempfile.TemporaryDirectory(prefix="gpd-download-") as folder:
                    path = recording_path(Path(folder), label)
                    content = write_to(path).read_bytes()
                client.send_file_download(path.name, content, save_immediately=True)
            except (OSError, ValueError) as e:
                text = f"**Download failed:** {e}"
                self.loop.post(lambda: self._message(text))
                return
            self.loop.post(lambda: self._message(f"Sent `{path.name}` ({len(content) / 1e6:.1f} MB) to the browser."))

        threading.Thread(target=send, daemon=True, name="gpd-download").start()

    # ------------------------------------------------------------------ drawing (on the loop)

    def _message(self, text: str) -> None:
        self.controls.message.content = text

    def draw(self) -> None:
        """Draw the step, waypoint, focused sample and stitch event the controls ask for."""
        c = self.controls
        history, trace = self._history, self._trace
        if history is None:
            return
        frame = history.frame_at(int(c.step_slider.value))
        if frame is None:
            return
        focus, ghost = self._draw_focus(history, frame)
        waypoint = min(int(c.waypoint.value), len(frame.best_q) - 1)
        if focus is not None and ghost is None:
            ghost = history.sample_path(frame.t, *focus)[waypoint]
        self._run_view.show_step(
            frame,
            waypoint,
            c.arrows_on(),
            float(c.arrow_scale.value),
            c.samples_on.value,
            focus,
            ghost,
            c.every.value,
            stitched=trace is not None and trace.final_hands is not None,
        )
        c.readout.content = readout(history, frame, self._exact)
        self._draw_compared(history, frame)
        if len(history) != self._plotted:
            self._plotted = len(history)
            c.plot_costs(*history.cost_series())
        if trace is not None:
            event = int(c.event.value)
            self._run_view.show_stitching(trace, event)
            if 0 <= event < len(trace.events):
                c.event_text.content = f"**Event {event + 1} / {len(trace.events)}:** {trace.events[event].text}"

    def _draw_compared(self, history: RunHistory, frame: StepFrame) -> None:
        """The run chosen in *Compare with* at the same step, and the two runs' readout."""
        c = self.controls
        other = self._shelf.get(c.compare.value)
        if other is None or other.history is history:
            self._run_view.show_compared(None)
            c.compare_text.content = NO_COMPARISON if len(c.compare.options) < 2 else PICK_COMPARISON
            return
        other_frame = other.history.frame_at(other_step(frame.t, other.history))
        self._run_view.show_compared(other_frame)
        kept = self._shelf.find(history)
        c.compare_text.content = compare_readout(history, self._run_options, frame, kept, other, other_frame)

    # ------------------------------------------------------------------ focus (on the loop)

    def _draw_focus(self, history: RunHistory, frame: StepFrame) -> tuple[tuple[int, int] | None, np.ndarray | None]:
        """Resolve the focus choice, ask for the sample's verdict once the run is finished, update the focus
        readout and plot. Returns the sample (None: all) and, at step 0 with *Waypoint* at the sample's first
        collision, the colliding configuration for the ghost (else None: the ghost rides the path)."""
        c = self.controls
        choice = c.focus.value
        focus = pick(choice, int(c.focus_sample.value), history.frame_at(0), self._exact)
        with self._lock:
            self._focus = focus
        if focus is None:
            self._focus_jump = None
            c.focus_text.content = focus_readout(history, frame, choice, None, None, None)
            c.plot_focus(None)
            return None, None
        final = history.sample_path(0, *focus) if history.finished else None
        if final is not None and focus not in self._verdicts:
            self._verdicts[focus] = None
            self._judge.judge(
                final,
                lambda verdict: self.loop.post(lambda: self._verdict_done(history, focus, verdict)),
                lambda text: self.loop.post(lambda: self._verdict_failed(history, focus, text)),
            )
        verdict = self._verdicts.get(focus)
        if self._focus_jump != focus and verdict is not None:  # newly focused, verdict in
            self._focus_jump = focus
            if not verdict.valid:  # the ghost to the first collision
                c.waypoint.value = verdict.waypoint
        c.focus_text.content = focus_readout(history, frame, choice, focus, verdict, final)
        if self._focus_plotted != (len(history), focus):
            self._focus_plotted = (len(history), focus)
            c.plot_focus((*history.sample_series(*focus), history.cost_series()[1][focus[0]]))
        failing = verdict is not None and not verdict.valid
        at_collision = failing and frame.t == 0 and int(c.waypoint.value) == verdict.waypoint
        return focus, np.asarray(verdict.config) if at_collision else None

    def _verdict_done(self, history: RunHistory, focus: tuple[int, int], verdict: Verdict) -> None:
        if history is self._history:
            self._verdicts[focus] = verdict
            self.loop.want()

    def _verdict_failed(self, history: RunHistory, focus: tuple[int, int], text: str) -> None:
        if history is self._history:
            _say(f"exact check of the focused sample failed: {text}")
            self._message(f"**pybullet's check of guide {focus[0] + 1} sample {focus[1]} failed:** {text}")


def readout(history: RunHistory, frame: StepFrame, exact: np.ndarray | None = None) -> str:
    """Step, per-guide min / mean cost and colliding samples (sphere model), as a markdown table.

    At step 0 (the run's final samples) also pybullet's verdict ``exact`` (G, N) beside the sphere
    model's, or that it is being computed.
    """
    g, n = frame.cost.shape
    final = frame.t == 0
    checking = "checking..."
    rows = [
        f"**Step t = {frame.t}** ({history.planner}, {g} guide(s) x {n} samples, best: guide "
        f"{frame.best[0] + 1} sample {frame.best[1]})",
        "",
        "| guide | min cost | mean cost | colliding (spheres) |" + (" free (pybullet) |" if final else ""),
        "|---|---|---|---|" + ("---|" if final else ""),
    ]
    for i, guide in enumerate(history.guides):
        row = (
            f"| {guide.name} | {frame.cost_min[i]:.3g} | {frame.cost_mean[i]:.3g} | "
            f"{int(frame.colliding[i].sum())} / {n} |"
        )
        if final:
            row += f" {checking if exact is None else int(exact[i].sum())} / {n} |"
        rows.append(row)
    row = f"| **all** | | | **{int(frame.colliding.sum())} / {g * n}** |"
    if final:
        row += f" **{checking if exact is None else int(exact.sum())} / {g * n}** |"
    rows.append(row)
    if final:
        verdict = (
            "pybullet's check is running"
            if exact is None
            else f"**{int(exact.sum())} by pybullet** (the exact check: collision-free along the path, within limits)"
        )
        rows += ["", f"Final samples free: {int((~frame.colliding).sum())} of {g * n} by the sphere model, {verdict}."]
    return "\n".join(rows)


def stitch_verdict(result: StitchResult, history: RunHistory, first_final: int) -> str:
    """One line on a stitching result: stitched, nothing to stitch (the best final sample was free), or failed.

    ``first_final``: the candidate index where the run's final samples begin.
    """
    if not result.success:
        return f"**Stitching failed:** {result.failure} ({result.time_s:.1f} s)"
    segments = result.segments
    stitches = sum(s.kind == "stitch" for s in segments)
    if stitches == 0 and len(segments) == 1:
        index = segments[0].candidate - first_final
        which = (
            f"guide {index // history.samples + 1} sample {index % history.samples}"
            if index >= 0
            else f"candidate {segments[0].candidate}"
        )
        return (
            f"**Nothing to stitch:** the best final sample ({which}) is collision-free under pybullet, kept "
            f"as it is ({counted(len(result.path), 'waypoint')}, {result.time_s:.1f} s)"
        )
    made = counted(stitches, "RRT-Connect stitch", "RRT-Connect stitches")
    verdict = f"**Stitched:** {counted(len(segments), 'segment')} ({made}), {counted(len(result.path), 'waypoint')}"
    if result.smoothed is not None and result.smoothed.degree is not None:
        verdict += f", smoothed to a degree-{result.smoothed.degree} polynomial"
    return f"{verdict} ({result.time_s:.1f} s)"
