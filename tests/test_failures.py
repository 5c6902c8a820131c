"""Browsing a benchmark's failures: records read back, reasons, what is left out (the app's folder in a browser:
``tests/browser/test_failures_page.py``)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from conftest import ROOT
from gpd_viz.viz.failures import REASONS, read_failures, reason_of
from utils import write_failure_records


@pytest.fixture
def records_file(tmp_path):
    return write_failure_records(tmp_path / "records.json")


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
    assert (gpds.late_updates, gpds.refine_steps) == (1, 0)  # a replay naming no levers ran without them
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


def test_a_failure_opens_with_the_levers_its_run_had(tmp_path):
    path = write_failure_records(tmp_path / "records.json")
    data = json.loads(path.read_text())
    data["records"][0]["replay"] += " --late-updates 2 --refine-steps 16"
    path.write_text(json.dumps(data))
    first = read_failures(path, ROOT).entries[0]
    assert (first.planner, first.late_updates, first.refine_steps) == ("gpd", 2, 16)
