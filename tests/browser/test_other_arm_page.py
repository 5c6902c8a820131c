"""The iiwa's scene in the app as a user starts it (``python app.py --scene scenes/iiwa_dresser.json``, no
--checkpoint: the robot's own prior is the default): Run, scrub, Stitch, Focus and Save, as for the Panda."""

from __future__ import annotations

import re

import pytest
from rerun.chunk import RrdReader

from conftest import SCENES
from gpd_viz.viz.browser import run_once, scrub_to
from utils import choose, needs_chromium, open_page, pixels, start_app

STITCHED = "text=/Stitched:|Nothing to stitch:|Stitching failed:/"


@needs_chromium
@pytest.mark.slow
def test_the_iiwas_scene_runs_stitches_focuses_and_saves(browser, tmp_path):
    args = ["--scene", str(SCENES / "iiwa_dresser.json"), "--samples", "4", "--recordings-dir", str(tmp_path)]
    with start_app(args, tmp_path) as (url, process):
        page = open_page(browser, url, {"width": 1100, "height": 720})
        # the file's name, or its path when the bundled scenes are another checkout's
        assert page.get_by_role("combobox", name="Scene").input_value().endswith("iiwa_dresser.json")
        run_once(page, 1)
        page.get_by_text(re.compile(r"\d+ of 4 pass pybullet")).first.wait_for()  # the robot's own prior ran
        scrub_to(page, 8)
        page.get_by_role("button", name="Stitch").click()
        page.locator(STITCHED).first.wait_for(timeout=300_000)
        assert page.locator("text=/Stitched:|Nothing to stitch:/").count() >= 1  # the iiwa's prior plans it
        choose(page, "Focus", "best")
        page.get_by_text("Focus: guide 1 ").wait_for()
        page.get_by_text("pybullet at step 0: ").wait_for(timeout=120_000)
        page.get_by_role("button", name="Save recording").click()
        page.get_by_text(re.compile("Saved .*iiwa_dresser.rrd")).wait_for(timeout=120_000)
        rgb = pixels(page.screenshot())
        assert rgb.std() > 20  # the scene is drawn, not a blank canvas
    entities = {str(chunk.entity_path) for chunk in RrdReader(tmp_path / "iiwa_dresser.rrd").stream()}
    assert any("lbr_iiwa_link_7" in e for e in entities) and not any("panda" in e for e in entities)
