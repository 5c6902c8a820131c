"""Runs kept for comparison and the readout of two (gpd_viz.viz.compare; in the page:
``tests/browser/test_compare_page.py``)."""

from __future__ import annotations

import numpy as np

from gpd_viz.costs import PRESETS, Preset
from gpd_viz.planners import Options
from gpd_viz.viz.compare import (
    KEPT_RUNS,
    KEPT_SAMPLE_STEPS,
    NONE,
    KeptRun,
    RunShelf,
    compare_readout,
    other_step,
    sample_steps,
)
from gpd_viz.viz.history import RunHistory, StepFrame


class Steps(RunHistory):
    """A history of ``steps + 1`` steps without a planner: only its length matters to the shelf."""

    def __init__(self, number: int, steps: int = 64, guides=PRESETS[Preset.ONE_GUIDE]):
        super().__init__("gpd", guides, 4, number, None, number=number)
        self._steps = [None] * (steps + 1)


def frame(cost, colliding, t: int) -> StepFrame:
    cost = np.asarray(cost, float)
    empty = np.zeros((*cost.shape, 1, 3))
    return StepFrame(t, empty, empty, empty, empty, cost, np.asarray(colliding), (0, 0), np.zeros(1))


def kept(number: int, **kwargs) -> KeptRun:
    history = Steps(number, **kwargs)
    return KeptRun(history, Options(samples=4, seed=number), np.array([[True, False, True, True]]), 1.5 * number)


def test_the_shelf_keeps_the_last_runs_and_never_offers_the_one_on_show():
    shelf = RunShelf()
    runs = [kept(n) for n in range(1, KEPT_RUNS + 3)]
    for run in runs:
        shelf.add(run)
    newest = runs[-1]
    assert shelf.labels(newest.history) == (NONE, *(r.label for r in reversed(runs[2:-1])))
    assert shelf.get(runs[0].label) is None and shelf.find(runs[1].history) is None  # the oldest are gone
    assert shelf.get(runs[3].label) is runs[3]
    assert runs[3].label == "run 4: gpd, seed 4, 4 samples, scale 1, T 64"
    shelf.clear()
    assert shelf.labels(None) == (NONE,)


def test_the_readout_sets_the_two_runs_side_by_side():
    single, seven = PRESETS[Preset.ONE_GUIDE], PRESETS[Preset.SEVEN_GUIDES]
    other = kept(1, steps=16, guides=seven)
    shown = Steps(2)
    assert other_step(40, other.history) == 16 and other_step(3, other.history) == 3
    text = compare_readout(
        shown,
        Options(samples=4, seed=2, scale=2.0),
        frame([[0.5, 2.0, 3.0, 4.0]], [[False, True, True, False]], t=40),
        None,  # still running
        other,
        frame(np.arange(28).reshape(7, 4) + 1.0, np.zeros((7, 4), bool), t=16),
    )
    assert "**Run 2 against run 1**, at t = 40 and t = 16" in text
    assert "| what | gpd, seed 2, 4 samples, scale 2, T 64 | gpd, seed 1, 4 samples, scale 1, T 16 |" in text
    assert "| colliding at t (spheres) | 2 / 4 | 0 / 28 |" in text
    assert "| min cost at t, swept-3cm | 0.5 | 17 |" in text  # in both: matched by name (the 5th of seven)
    for i, guide in enumerate(seven):
        if guide.name != single[0].name:  # the other run's own guides
            assert f"| min cost at t, {guide.name} | - | {4 * i + 1:g} |" in text
    assert "| final samples free (pybullet) | running | 3 / 4 |" in text
    assert "| time to the last step | running | 1.5 s |" in text


def test_the_shelf_keeps_two_seven_guide_runs_of_32_samples_and_four_smaller_ones():
    """Bounded in memory as well as in runs: a kept run's steps and frames grow with guides x samples x steps."""
    seven = PRESETS[Preset.SEVEN_GUIDES]
    shelf = RunShelf()
    big = []
    for number in range(1, 4):
        history = Steps(number, guides=seven)
        history.samples = 32
        big.append(KeptRun(history, Options(samples=32, seed=number), np.ones((7, 32), bool), 5.0))
        shelf.add(big[-1])
    assert sample_steps(big[0].history) == 7 * 32 * 65 and KEPT_SAMPLE_STEPS == 2 * 7 * 32 * 65
    assert shelf.find(big[0].history) is None and shelf.labels(None) == (NONE, big[2].label, big[1].label)
    for number in range(4, 9):  # gpd x 4: the run bound holds
        shelf.add(kept(number))
    assert len(shelf.labels(None)) == 1 + KEPT_RUNS
