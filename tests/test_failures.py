"""Browsing a benchmark's failures: records read back, reasons, what is left out, and the app's folder."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import ROOT
from gpd_viz.viz.failures import REASONS, read_failures, reason_of
from utils import choose, needs_chromium, open_page, start_app

BENCH = ROOT / "docs" / "bench" / "hard_cpu_2026-12-15.json"


def _records() -> list[dict]:
    """Real records of the hard-set benchmark: a gpd collision, an rrt-connect timeout, a gpds stitch failure
    and a success, then records this checkout cannot open."""
    records = json.loads(BENCH.read_text())["records"]

    def first(planner: str, mark: str | None) -> dict:
        return next(
            r
            for r in records
            if r["planner"] == planner and (r["success"] if mark is None else mark in (r["failure"] or ""))
        )

    chosen = [
        first("gpd", "collides with"),
        first("rrt-connect", "no path"),
        first("gpds", "no stitch"),
        first("gpd", None),
    ]
    elsewhere = dict(chosen[0], replay=chosen[0]["replay"].replace("scenes/", "/elsewhere/scenes/"), seed=5)
    older = {k: v for k, v in chosen[0].items() if k != "replay"}
    invalid = dict(chosen[0], failure="invalid problem: goal: joint limit")
    return [*chosen, elsewhere, older, invalid]


@pytest.fixture
def records_file(tmp_path):
    path = tmp_path / "records.json"
    path.write_text(json.dumps({"options": {}, "records": _records()}))
    return path


def test_reasons_of_the_benchmarks_failure_texts():
    texts = {
        "waypoint 3: panda_link6 collides with obstacle 'top' (0.4 mm deep)": "collides",
        "waypoint 9: self-collision: panda_link7 with panda_hand (1.0 mm deep)": "collides",
        "waypoint 2: joint limit: panda_joint4 = -3.1 outside [-3.0718, -0.0698]": "limits",
        "misses the goal by 0.0200 rad": "goal not reached",
        "no stitch from candidate 3 at waypoint 20 (12 attempts)": "no stitch",
        "stitching took over 5 CPU s": "no stitch",
        "no path found in 2 CPU s (Timeout)": "no path",
        "path has non-finite values": "other",
    }
    assert {text: reason_of(text) for text in texts} == texts
    assert set(texts.values()) == set(REASONS)


def test_records_are_read_and_what_cannot_be_opened_is_named(records_file):
    failures = read_failures(records_file, ROOT)
    assert failures.records == 7
    assert [(f.planner, f.reason) for f in failures.entries] == [
        ("gpd", "collides"),
        ("rrt-connect", "no path"),
        ("gpds", "no stitch"),
    ]
    gpds = failures.entries[2]
    assert gpds.app_planner == "gpd" and gpds.samples == 32 and (ROOT / gpds.scene).exists()
    assert failures.entries[1].app_planner is None  # the app does not run rrt-connect
    assert len(failures.notes) == 3
    assert any("missing here (e.g. /elsewhere/scenes/" in note for note in failures.notes)
    assert any("without a replay command" in note for note in failures.notes)
    assert any("invalid problems" in note for note in failures.notes)
    assert [f.planner for f in failures.filtered(reason="no stitch")] == ["gpds"]
    assert failures.filtered(planner="gpd", set="no such set") == []


@pytest.mark.parametrize(
    ("text", "message"),
    [("{not json", "not JSON"), ('{"records": [1, 2]}', "expected bench --json output"), ("[]", "expected bench")],
)
def test_a_file_that_is_not_records_is_named(tmp_path, text, message):
    path = tmp_path / "bad.json"
    path.write_text(text)
    with pytest.raises(ValueError, match=f"--records {path}: {message}"):
        read_failures(path, ROOT)
    done = subprocess.run(
        [sys.executable, str(ROOT / "app.py"), "--records", str(path), "--port", "1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode != 0 and f"--records {path}" in done.stderr


@needs_chromium
@pytest.mark.slow
def test_the_failures_folder_opens_filters_and_steps(browser, records_file, tmp_path):
    with start_app(["--records", str(records_file)], tmp_path) as (url, _process):
        page = open_page(browser, url, {"width": 1100, "height": 900})
        page.get_by_text("3 failure(s)").wait_for()
        assert page.get_by_text("missing here").count() >= 1
        first = read_failures(records_file, ROOT).entries
        # the app starts on the first failure, set up as the benchmark ran it
        page.get_by_text(f"Scene: {first[0].problem}").first.wait_for()
        page.get_by_text("ready to Run as gpd").first.wait_for()
        assert page.get_by_label("Seed", exact=True).input_value() == str(first[0].seed)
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
