"""Browsing a benchmark's failures in the app: its folder of failures opens, filters and steps."""

from __future__ import annotations

import pytest

from conftest import ROOT
from gpd_viz.viz.failures import read_failures
from utils import choose, needs_chromium, open_page, start_app, write_failure_records


@needs_chromium
@pytest.mark.slow
def test_the_failures_folder_opens_filters_and_steps(browser, tmp_path):
    records_file = write_failure_records(tmp_path / "records.json")
    with start_app(["--records", str(records_file)], tmp_path) as (url, _process):
        page = open_page(browser, url, {"width": 1100, "height": 900})
        page.get_by_text("3 failure(s)").wait_for()
        assert page.get_by_text("missing here").count() >= 1
        first = read_failures(records_file, ROOT).entries
        # the app starts on the first failure, set up as the benchmark ran it
        page.get_by_text(f"Scene: {first[0].problem}").first.wait_for()
        page.get_by_text("ready to Run as gpd").first.wait_for()
        assert page.get_by_label("Seed", exact=True).input_value() == str(first[0].seed)
        assert page.get_by_label("Refine steps", exact=True).input_value() == "0"  # as that benchmark ran
        # a filter narrows the list; Next opens its failure
        choose(page, "By reason", "no stitch")
        page.get_by_text("1 failure(s) match").wait_for()
        page.get_by_role("button", name="Next").click()
        page.get_by_text(f"Scene: {first[2].problem}").first.wait_for()
        page.get_by_text(f"{first[2].label} (no stitch)").first.wait_for()
        assert page.get_by_label("Seed", exact=True).input_value() == str(first[2].seed)
        # the opened failure is ready to Run
        page.get_by_role("button", name="Run").click()
        page.get_by_text("done in").wait_for(timeout=240_000)
        # a planner the app does not run: its problem opens with its seed, and the panel says so
        choose(page, "By reason", "(any)")
        choose(page, "By planner", "rrt-connect")
        page.get_by_role("button", name="Previous").click()
        page.get_by_text("rrt-connect does not run in the app").first.wait_for()
        page.get_by_text(f"Scene: {first[1].problem}").first.wait_for()
