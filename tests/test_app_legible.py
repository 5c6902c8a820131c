"""The app stays legible at many samples: few, capped gradient arrows, and the final path in view after Stitch."""

from __future__ import annotations

import numpy as np
import pytest

from gpd_viz.viz.run_view import ARROW_CAP, FINAL_COLOR, MANY_SAMPLES, arrow_ends, arrow_samples, shown_samples
from utils import needs_chromium, open_page, pixels, start_app

LEGIBLE_VIEWPORT = {"width": 1400, "height": 850}  # the size the app was judged at


def test_arrows_are_capped_along_their_direction():
    start = np.zeros((3, 3))
    moved = np.array([[0.001, 0, 0], [0, 0.5, 0], [0, 0, -2.0]])
    ends = arrow_ends(start, moved, scale=5.0)
    np.testing.assert_allclose(ends[0], [0.005, 0, 0])  # short: scaled, not capped
    np.testing.assert_allclose(ends[1], [0, ARROW_CAP, 0])
    np.testing.assert_allclose(ends[2], [0, 0, -ARROW_CAP])
    np.testing.assert_allclose(arrow_ends(start, start, 5.0), start)  # no update, no arrow, no division by 0


def test_arrows_are_drawn_for_each_guides_best_and_worst_sample():
    cost = np.array([3.0, 0.5, 9.0, 2.0])
    assert arrow_samples(cost, every=False).tolist() == [1, 2]
    assert arrow_samples(cost, every=True).tolist() == [0, 1, 2, 3]
    assert arrow_samples(np.ones(1), every=False).tolist() == [0]


def test_above_many_samples_each_guides_lowest_cost_paths_are_drawn():
    rng = np.random.default_rng(0)
    cost = rng.random((7, 32))
    shown = shown_samples(cost, every=False)
    assert shown.shape == (7, MANY_SAMPLES // 7)
    for g in range(7):
        assert set(shown[g]) == set(np.argsort(cost[g])[: MANY_SAMPLES // 7])
    assert shown_samples(cost, every=True).shape == (7, 32)
    assert shown_samples(cost[:2], every=False).shape == (2, 32)  # 64 samples: all of them


def _final_pixels(png: bytes) -> int:
    rgb = pixels(png)
    return int((np.abs(rgb - np.array(FINAL_COLOR)).max(axis=-1) < 40).sum())


@needs_chromium
@pytest.mark.slow
def test_the_final_path_shows_after_stitch_at_224_samples(browser, tmp_path):
    with start_app(["--planner", "gpd-7g", "--samples", "32", "--recordings-dir", str(tmp_path)], tmp_path) as (
        url,
        _process,
    ):
        page = open_page(browser, url, LEGIBLE_VIEWPORT)
        assert page.get_by_text("Colours:").count() == 1  # the legend
        page.get_by_role("button", name="Run").click()
        page.get_by_text("done in").wait_for(timeout=300_000)
        page.get_by_text("Step t = 0 ").wait_for()
        page.wait_for_timeout(3000)  # the last scene update drawn
        before = _final_pixels(page.screenshot())
        page.get_by_role("button", name="Stitch").click()
        page.get_by_text("Stitched").or_(page.get_by_text("Nothing to stitch")).first.wait_for(timeout=300_000)
        page.wait_for_timeout(3000)
        after = _final_pixels(page.screenshot())
    # the goal ghost is green too (and shows in both): the final path is what Stitch added
    assert after - before > 200, (before, after)  # 0 when the samples hid it
