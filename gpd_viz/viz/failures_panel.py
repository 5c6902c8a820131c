"""The app's *Failures* folder: a benchmark's failures, filtered, opened one at a time, ready to Run.

Picking a failure (its dropdown, or Previous / Next) opens its problem in the app and sets the run
controls to the benchmark's planner, seed, samples and T. Filters narrow the list by planner, set and
reason (:data:`~gpd_viz.viz.failures.REASONS`).
"""

from __future__ import annotations

from collections.abc import Callable

import viser

from ..importers import open_problem
from ..scene import Scene
from . import APP_PLANNERS
from .controls import Controls
from .draw_loop import DrawLoop
from .failures import Failure, Failures

ANY = "(any)"
NONE = "(none)"
PAGE = 200  # failures the dropdown lists at a time: a benchmark has thousands; Next and Previous page on


class FailuresPanel:
    def __init__(
        self,
        server: viser.ViserServer,
        failures: Failures,
        source: str,
        open_scene: Callable[[Callable[[], Scene], str], bool],
        controls: Controls,
        loop: DrawLoop,
        order: float,
    ):
        """The folder at ``order`` in the panel; ``open_scene(read, label)`` shows a scene (``App.open``).
        The first failure, if any, is taken as already open: the app starts on it."""
        self._failures, self._open_scene, self._controls, self._loop = failures, open_scene, controls, loop
        self._shown: list[Failure] = failures.entries
        gui = server.gui
        entries = failures.entries
        with gui.add_folder("Failures", order=order):
            summary = f"**{len(entries)} failure(s)** of {failures.records} records in `{source}`."
            gui.add_markdown("  \n".join([summary, *failures.notes]))
            self.planner = gui.add_dropdown("By planner", (ANY, *sorted({f.planner for f in entries})))
            self.set = gui.add_dropdown("By set", (ANY, *sorted({f.set for f in entries})))
            self.reason = gui.add_dropdown("By reason", (ANY, *sorted({f.reason for f in entries})))
            self.failure = gui.add_dropdown("Failure", self._page(self._labels(entries), 0))
            self.previous = gui.add_button("Previous", icon=viser.Icon.ARROW_LEFT)
            self.next = gui.add_button("Next", icon=viser.Icon.ARROW_RIGHT)
            self.detail = gui.add_markdown("")
        if entries:
            self._loop.call(lambda: self._set_controls(entries[0]))
        for dropdown in (self.planner, self.set, self.reason):
            dropdown.on_update(lambda _: self._filter())
        # A browser's pick opens the failure; the server's own sets (Previous, Next, a new filter) call back
        # too, on the draw loop, and are left to the code that made them.
        self.failure.on_update(lambda event: event.client is not None and self._open(event.target.value))
        self.previous.on_click(lambda _: self._step(-1))
        self.next.on_click(lambda _: self._step(+1))

    @staticmethod
    def _labels(entries: list[Failure]) -> list[str]:
        return [f"{i + 1}. {f.label}" for i, f in enumerate(entries)]

    @staticmethod
    def _page(labels: list[str], index: int) -> tuple[str, ...]:
        """The dropdown's options: the page of ``labels`` that holds ``index``."""
        first = index // PAGE * PAGE
        return tuple(labels[first : first + PAGE]) or (NONE,)

    def _say(self, text: str) -> None:
        self._loop.post(lambda: setattr(self.detail, "content", text))

    def _filter(self) -> None:
        chosen = [None if d.value == ANY else d.value for d in (self.planner, self.set, self.reason)]
        self._shown = self._failures.filtered(*chosen)
        options = self._page(self._labels(self._shown), 0)
        self._loop.post(lambda: setattr(self.failure, "options", options))
        self._say(f"{len(self._shown)} failure(s) match: pick one, or press **Next**.")

    def _step(self, delta: int) -> None:
        labels = self._labels(self._shown)
        if not labels:
            return
        index = (labels.index(self.failure.value) if self.failure.value in labels else -1) + delta
        index %= len(labels)
        options = self._page(labels, index)

        def show() -> None:
            self.failure.options = options
            self.failure.value = labels[index]

        self._loop.call(show)
        self._open(labels[index])

    def _open(self, label: str) -> None:
        labels = self._labels(self._shown)
        if label not in labels:
            return
        failure = self._shown[labels.index(label)]
        self._say(f"Opening **{failure.label}**...")
        if self._open_scene(lambda: open_problem(failure.scene, failure.key).problem.scene, failure.label):
            self._loop.call(lambda: self._set_controls(failure))
        else:
            self._say(f"**{failure.label}**: its problem could not be opened (the scene status says why).")

    def _set_controls(self, failure: Failure) -> None:
        """The run controls as the benchmark ran the failure, and what it was (on the loop)."""
        c = self._controls
        runs = failure.app_planner in APP_PLANNERS
        if runs:
            c.planner.value = failure.app_planner
        c.seed.value = failure.seed
        c.samples.value = failure.samples
        if failure.steps is not None:
            c.steps.value = min(failure.steps, c.steps.max)
        c.late_updates.value, c.refine_steps.value = failure.late_updates, failure.refine_steps
        how = (
            f"ready to **Run** as **{failure.app_planner}**"
            if runs
            else f"**{failure.planner}** does not run in the app: its problem is open with its seed"
        )
        steps = f"T = {failure.steps}" if failure.steps is not None else "the model's T"
        self.detail.content = (
            f"**{failure.label}** ({failure.reason}): {failure.text}  \n"
            f"Seed {failure.seed}, {failure.samples} samples per guide, {steps}, {failure.late_updates} late "
            f"update(s), {failure.refine_steps} refine steps; {how}."
        )
