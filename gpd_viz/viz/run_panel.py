"""Running the planner from the browser: the run panel's buttons, the kept history, the drawing.

Threads: viser calls the callbacks on its pool; the planner's streams run on a
:class:`~gpd_viz.viz.runner.Worker`; one drawing thread draws whatever the sliders ask
for, newest request first. A callback never waits for the planner or for drawing, so
browsers stay responsive during a run, and a step that arrives while the previous one
is still being sent is drawn as soon as the sender is free (older requests are dropped).
"""

from __future__ import annotations

import dataclasses
import sys
import threading
import time
from pathlib import Path

import numpy as np
import viser

from ..costs import PRESETS, Guide
from ..planners import (PLANNERS, Context, Options, ProblemError, diffusion_steps, stitch_candidates,
                        stitch_stream)
from .controls import Controls
from .history import RunHistory, frame_from_step
from .recorder import entity_name, write_recording
from .run_view import RunView
from .runner import Worker
from .scene_view import PreparedScene, SceneView, urdf_configuration
from .stitch_trace import StitchTrace

PLAY_SECONDS = 4.0  # an animation of the chosen trajectory, whatever its number of waypoints

# s: during a run, at most one draw per this interval (every step is kept; the newest is drawn).
LIVE_DRAW_INTERVAL = 0.2


def _say(text: str) -> None:
    print(f"gpd_viz: {text}", file=sys.stderr, flush=True)


class RunPanel:
    def __init__(self, server: viser.ViserServer, scene_view: SceneView, prepared: PreparedScene, options: Options,
                 steps: int, planner: str = "gpd"):
        self._server, self._scene_view = server, scene_view
        self._options = options
        self._wanted = threading.Event()  # set: the drawing thread should draw the sliders' choice
        self._lock = threading.RLock()  # the run state below, between callbacks and worker threads
        self._context: Context | None = None
        self._problem: str | None = None
        self._worker: Worker | None = None
        self._history: RunHistory | None = None
        self._trace: StitchTrace | None = None
        self._started = 0.0
        self._plotted = 0  # steps in the cost plot
        self._playing = False
        self.controls = c = Controls(server, steps, planner, options.samples, options.seed, options.steps or steps)
        self._run_view = RunView(server, prepared.urdf, prepared.scene.robot.finger_opening)
        self.set_scene(prepared)
        c.planner.on_update(lambda _: c.set_guides(self._preset()))
        c.run.on_click(lambda _: self.run(step_only=False))
        c.step.on_click(lambda _: self.run(step_only=True))
        c.stitch.on_click(lambda _: self.stitch())
        c.play.on_click(lambda _: self.play())
        c.save.on_click(lambda _: self.save())
        for widget in (c.step_slider, c.waypoint, c.samples_on, c.arrow_scale, c.event):
            widget.on_update(lambda _: self._wanted.set())
        threading.Thread(target=self._draw_loop, daemon=True, name="gpd-draw").start()

    # ------------------------------------------------------------------ scene

    @property
    def history(self) -> RunHistory | None:
        """The run on show (the one running, or the last one)."""
        return self._history

    @property
    def problem(self) -> str | None:
        """Why the current scene cannot be planned, or None."""
        return self._problem

    def set_scene(self, prepared: PreparedScene) -> None:
        """A new scene: stop and forget the old run, check the new problem."""
        with self._lock:
            self._stop_worker()
            if self._context is not None:
                self._context.close()
            self._history, self._trace, self._context = None, None, None
            self._run_view.clear()
            self._run_view.set_robot(prepared.urdf, prepared.scene.robot.finger_opening)
            self._prepared = prepared
            try:
                self._context = Context.build(prepared.scene, device=self._options.device)
                self._run_view.set_held(self._context.robot)
                self._problem = None
                self._message("")
            except ProblemError as e:
                self._run_view.set_held(None)
                self._problem = str(e)
                _say(f"{prepared.scene.name}: cannot plan: {e}")
                self._message(f"**Cannot plan this scene:** {e}")
            self.controls.readout.content = "No run yet: press **Run** or **Step**."
            self.controls.record_path.value = f"recordings/{entity_name(Path(prepared.scene.source or 'scene').stem)}.rrd"

    def _stop_worker(self) -> None:
        if self._worker is not None:
            self._worker.cancel()
            self._worker.join(timeout=60)  # at most one planner step
            self._worker = None

    # ------------------------------------------------------------------ run, step

    def _preset(self) -> tuple[Guide, ...]:
        return PRESETS[PLANNERS[self.controls.planner.value].preset]

    def run(self, step_only: bool) -> None:
        """Run (stream all steps) or Step (one step; the first Step starts a paused run)."""
        with self._lock:
            worker = self._worker
            if worker is not None and worker.alive and self._trace is None:
                if step_only:
                    worker.allow()
                else:
                    worker.run_free()
                return
            self._start_run(free=not step_only)

    def _start_run(self, free: bool) -> None:
        c = self.controls
        if self._context is None:
            self._message(f"**Cannot plan this scene:** {self._problem}")
            return
        guides = c.guides()
        if not guides:
            self._message("**Tick at least one guide.**")
            return
        self._stop_worker()
        name = c.planner.value
        options = dataclasses.replace(self._options, samples=int(c.samples.value), seed=int(c.seed.value),
                                      scale=float(c.scale.value), steps=int(c.steps.value))
        c.step_slider.max = options.steps  # the slider scrubs this run's T + 1 records
        self._run_options = options
        self._history = history = RunHistory(name, guides, options.samples, options.seed)
        self._trace = None
        self._plotted = 0
        self._run_view.new_run(len(guides))
        c.set_run_guides(guides, self._wanted.set)
        c.set_events(0)
        c.event_text.content = "Press **Stitch** after a run."
        context = self._context
        self._message(f"Running **{name}**: {len(guides)} guide(s) x {options.samples} samples...")
        self._started = time.perf_counter()

        def on_step(step) -> None:
            frame = frame_from_step(context, step)
            history.append(step, frame)
            c.step_slider.value = frame.t  # follow the run as it goes
            self._wanted.set()

        def on_done(_) -> None:
            best = history.frames[-1]
            self._message(f"**{name}** done in {time.perf_counter() - self._started:.1f} s: "
                          f"{int((~best.colliding).sum())} of {best.colliding.size} samples collision-free "
                          f"(sphere model). **Stitch** next, or scrub the steps.")

        self._worker = Worker(lambda: diffusion_steps(PLANNERS[name], context, options, guides), on_step, on_done,
                              self._failed("Run"), free=free).start()
        if not free:
            self._worker.allow()

    def _failed(self, what: str):
        def on_error(text: str) -> None:
            _say(f"{what.lower()} failed: {text}")
            self._message(f"**{what} failed:** {text}")
        return on_error

    # ------------------------------------------------------------------ stitch

    def stitch(self) -> None:
        with self._lock:
            history = self._history
            if history is None or not history.finished:
                self._message("**Stitch** needs a finished run: press **Run** first.")
                return
            if self._worker is not None and self._worker.alive:
                self._message("Busy: wait for the current stitching to finish.")
                return
            context, options = self._context, self._run_options
            candidates, final = stitch_candidates(history.steps)
            trace = StitchTrace(context, candidates.double().cpu().numpy())
            self._trace = trace
            self._message(f"Stitching {len(candidates)} candidates...")

            def on_record(record) -> None:
                trace.add(record)
                self._show_events(trace)

            def on_done(result) -> None:
                trace.finish(result)
                self._show_events(trace)
                self.controls.event.value = len(trace.events) - 1
                verdict = (f"**Stitched:** {len(result.segments)} segments, {len(result.path)} waypoints"
                           if result.success else f"**Stitching failed:** {result.failure}")
                if result.smoothed is not None and result.smoothed.degree is not None:
                    verdict += f", smoothed to a degree-{result.smoothed.degree} polynomial"
                self._message(f"{verdict} ({result.time_s:.1f} s). Step through the events below; **Play** "
                              f"animates the {'stitched path' if result.success else 'best sample'}.")

            self._worker = Worker(lambda: stitch_stream(context, candidates, options, final), on_record, on_done,
                                  self._failed("Stitching")).start()

    def _show_events(self, trace: StitchTrace) -> None:
        self.controls.set_events(len(trace.events))
        self._wanted.set()

    # ------------------------------------------------------------------ play, save

    def chosen_path(self) -> np.ndarray | None:
        """The stitched path if there is one, else the best sample of the step on show."""
        with self._lock:
            if self._trace is not None and self._trace.final is not None:
                return self._trace.final
            frame = self._history.frame_at(int(self.controls.step_slider.value)) if self._history else None
            return frame.best_q if frame is not None else None

    def play(self) -> None:
        path = self.chosen_path()
        if path is None:
            self._message("Nothing to play yet: press **Run** first.")
            return
        if self._playing:
            return
        self._playing = True
        threading.Thread(target=self._animate, args=(path,), daemon=True, name="gpd-play").start()

    def _animate(self, path: np.ndarray) -> None:
        robot, urdf = self._scene_view.robot, self._prepared.urdf
        opening = self._prepared.scene.robot.finger_opening
        frames = np.linspace(0, len(path) - 1, min(len(path), 80)).round().astype(int)
        try:
            for k in frames:
                robot.update_cfg(urdf_configuration(urdf, path[k], opening))
                time.sleep(PLAY_SECONDS / len(frames))
            time.sleep(1.0)
            robot.update_cfg(urdf_configuration(urdf, self._prepared.scene.start, opening))
        finally:
            self._playing = False

    def save(self) -> None:
        with self._lock:
            history, trace, context = self._history, self._trace, self._context
        if history is None or len(history) == 0:
            self._message("Nothing to save yet: press **Run** first.")
            return
        path = Path(self.controls.record_path.value)

        def write() -> None:
            try:
                written = write_recording(path, context, history.guides, history.frames, trace)
            except (OSError, ValueError) as e:
                self._failed("Saving")(str(e))
                return
            self._message(f"Saved `{written}` ({len(history)} steps). Open it with `rerun {written}`.")
            _say(f"saved recording {written}")

        threading.Thread(target=write, daemon=True, name="gpd-save").start()

    # ------------------------------------------------------------------ drawing

    def _message(self, text: str) -> None:
        self.controls.message.content = text

    def _draw_loop(self) -> None:
        while True:
            self._wanted.wait()
            self._wanted.clear()
            try:
                self.draw()
            except Exception as e:  # noqa: BLE001 - a drawing bug must not end the drawing thread
                _say(f"drawing failed: {type(e).__name__}: {e}")
            worker = self._worker
            if worker is not None and worker.alive:  # streaming: leave the cores to the planner between draws
                time.sleep(LIVE_DRAW_INTERVAL)

    def draw(self) -> None:
        """Draw the step, waypoint and stitch event the sliders ask for."""
        c = self.controls
        with self._lock:
            history, trace = self._history, self._trace
        if history is None:
            return
        frame = history.frame_at(int(c.step_slider.value))
        if frame is None:
            return
        waypoint = min(int(c.waypoint.value), len(frame.best_q) - 1)
        self._run_view.show_step(frame, waypoint, c.arrows_on(), float(c.arrow_scale.value), c.samples_on.value)
        c.readout.content = readout(history, frame)
        if len(history) != self._plotted:
            self._plotted = len(history)
            c.plot_costs(*history.cost_series())
        if trace is not None:
            event = int(c.event.value)
            self._run_view.show_stitching(trace, event)
            if 0 <= event < len(trace.events):
                c.event_text.content = f"**Event {event + 1} / {len(trace.events)}:** {trace.events[event].text}"


def readout(history: RunHistory, frame) -> str:
    """Step, per-guide min / mean cost and colliding samples, as a markdown table."""
    g, n = frame.cost.shape
    rows = [f"**Step t = {frame.t}** ({history.planner}, {g} guide(s) x {n} samples, best: guide "
            f"{frame.best[0] + 1} sample {frame.best[1]})", "",
            "| guide | min cost | mean cost | colliding |", "|---|---|---|---|"]
    for i, guide in enumerate(history.guides):
        rows.append(f"| {guide.name} | {frame.cost_min[i]:.3g} | {frame.cost_mean[i]:.3g} | "
                    f"{int(frame.colliding[i].sum())} / {n} |")
    rows.append(f"| **all** | | | **{int(frame.colliding.sum())} / {g * n}** |")
    return "\n".join(rows)
