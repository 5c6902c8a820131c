"""Runs kept for comparison: the app's finished runs on the scene on show, and a readout of two side by side.

Debugging compares runs: guidance scale 1 against 2, gpd against waypoint diffusion, seed 0 against seed 1. The
run panel keeps the last finished runs of the scene on show (a scene switch forgets them: their
paths belong to another problem). One of them can be drawn beside the run on show, at the same step t, in its
own colour family, and :func:`compare_readout` sets the two against each other.

A kept run holds its steps and their drawing frames, about 3 kB per sample and step: a gpd x 32 run about
6.4 MB, a gpd-7g x 32 run about 44 MB (docs/app.md). So the shelf is bounded in sample-steps as well as in
runs: two gpd-7g x 32 runs (the one on show and one to compare it with), or four smaller ones, which keeps
a long session's memory bounded too.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..planners import Options
from .history import RunHistory, StepFrame

KEPT_RUNS = 4
KEPT_SAMPLE_STEPS = 2 * 7 * 32 * 65  # guides x samples x steps of the kept runs: two gpd-7g x 32 runs of T = 64
NONE = "none"


def summary(history: RunHistory, options: Options) -> str:
    """What a run was: planner, seed, samples per guide, guidance scale and T."""
    return (
        f"{history.planner}, seed {options.seed}, {options.samples} samples, scale {options.scale:g}, "
        f"T {len(history) - 1}"
    )


def run_label(history: RunHistory, options: Options) -> str:
    """How a run is named where runs are set side by side (*Compare with*, a pair recording's views)."""
    return f"run {history.number}: {summary(history, options)}"


def sample_steps(history: RunHistory) -> int:
    """Guides x samples x steps: what a kept run's memory grows with."""
    return len(history.guides) * history.samples * len(history)


@dataclass(frozen=True)
class KeptRun:
    history: RunHistory
    options: Options
    exact: np.ndarray  # (G, N) bool: pybullet passes its final samples
    run_s: float  # s from Run pressed to its last step

    @property
    def label(self) -> str:
        """How the *Compare with* dropdown names it."""
        return run_label(self.history, self.options)


class RunShelf:
    """The last finished runs, newest last, within :data:`KEPT_RUNS` and :data:`KEPT_SAMPLE_STEPS`."""

    def __init__(self, size: int = KEPT_RUNS, sample_steps: int = KEPT_SAMPLE_STEPS):
        self._runs: deque[KeptRun] = deque(maxlen=size)
        self._sample_steps = sample_steps

    def add(self, run: KeptRun) -> None:
        """Keep ``run``, then forget the oldest runs while there are more than :data:`KEPT_RUNS` or more than
        :data:`KEPT_SAMPLE_STEPS` in all (the newest is always kept)."""
        self._runs.append(run)
        while len(self._runs) > 1 and sum(sample_steps(r.history) for r in self._runs) > self._sample_steps:
            self._runs.popleft()

    def clear(self) -> None:
        self._runs.clear()

    def find(self, history: RunHistory | None) -> KeptRun | None:
        return next((run for run in self._runs if run.history is history), None)

    def labels(self, shown: RunHistory | None) -> tuple[str, ...]:
        """:data:`NONE` and the kept runs other than ``shown``, newest first."""
        return (NONE, *(run.label for run in reversed(self._runs) if run.history is not shown))

    def get(self, label: str) -> KeptRun | None:
        return next((run for run in self._runs if run.label == label), None)


def other_step(t: int, history: RunHistory) -> int:
    """The step of a compared run drawn at the shown run's step t: the same t, or its own T if it has fewer."""
    return min(t, len(history) - 1)


def _cell(values: list[str]) -> str:
    return "| " + " | ".join(values) + " |"


def compare_readout(
    shown: RunHistory,
    shown_options: Options,
    shown_frame: StepFrame,
    kept: KeptRun | None,
    other: KeptRun,
    other_frame: StepFrame,
) -> str:
    """A markdown table of the run on show (``kept``: its record once finished, else None) against ``other``
    at the steps drawn: colliding samples, each guide's min cost (guides matched by name), pybullet's verdict
    on the final samples, and time."""

    def colliding(frame: StepFrame) -> str:
        return f"{int(frame.colliding.sum())} / {frame.colliding.size}"

    def verdict(run: KeptRun | None) -> str:
        return "running" if run is None else f"{int(run.exact.sum())} / {run.exact.size}"

    def seconds(run: KeptRun | None) -> str:
        return "running" if run is None else f"{run.run_s:.1f} s"

    rows = [
        f"**Run {shown.number} against run {other.history.number}**, at t = {shown_frame.t} and "
        f"t = {other_frame.t}; run {other.history.number} is drawn in **teal**, its best sample thick.",
        "",
        f"| | run {shown.number} | run {other.history.number} |",
        "|---|---|---|",
        _cell(["what", summary(shown, shown_options), summary(other.history, other.options)]),
        _cell(["colliding at t (spheres)", colliding(shown_frame), colliding(other_frame)]),
    ]
    for name in dict.fromkeys(g.name for g in (*shown.guides, *other.history.guides)):
        values = []
        for history, frame in ((shown, shown_frame), (other.history, other_frame)):
            index = next((i for i, g in enumerate(history.guides) if g.name == name), None)
            values.append("-" if index is None else f"{frame.cost_min[index]:.3g}")
        rows.append(_cell([f"min cost at t, {name}", *values]))
    rows.append(_cell(["final samples free (pybullet)", verdict(kept), verdict(other)]))
    rows.append(_cell(["time to the last step", seconds(kept), seconds(other)]))
    return "\n".join(rows)
