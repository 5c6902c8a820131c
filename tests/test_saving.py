"""Saving is safe when the app is shared: one folder, plain names, nothing overwritten unasked, downloads.

Whatever a browser sends is untrusted input. The names below are what any client could type into
*Recording file*; the app runs in this process, a real Chromium tab presses the buttons, and the disk is
read back afterwards.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import threading

import pytest
import viser
from rerun.chunk import RrdReader

from conftest import ROOT, SCENES
from gpd_viz.planners import Options
from gpd_viz.scene import load_scene
from gpd_viz.viz.app import App
from gpd_viz.viz.saving import MAX_NAME, SaveRefused, is_loopback, recording_path
from gpd_viz.viz.scene_view import prepare
from utils import RUN_TIMEOUT, START_TIMEOUT, free_port, needs_chromium, open_page


@pytest.mark.parametrize(
    "name, reason",
    [
        ("/tmp/evil.rrd", "is a path"),
        ("../x.rrd", "is a path"),
        ("..", "is a path"),
        ("sub/run.rrd", "is a path"),
        ("..\\x.rrd", "is a path"),
        ("run\x00.rrd", "control characters"),
        ("run\n.rrd", "control characters"),
        ("   ", "give the recording a file name"),
        ("a" * MAX_NAME, "characters long"),
    ],
)
def test_names_that_would_leave_the_folder_are_refused(tmp_path, name, reason):
    with pytest.raises(SaveRefused, match=reason):
        recording_path(tmp_path, name)


def test_names_are_reduced_to_plain_files_and_kept_from_overwriting(tmp_path):
    assert recording_path(tmp_path, "my run (2)") == tmp_path / "my_run__2_.rrd"
    assert recording_path(tmp_path, ".hidden.rrd") == tmp_path / "hidden.rrd"
    assert recording_path(tmp_path, "dresser-gpd.rrd") == tmp_path / "dresser-gpd.rrd"
    (tmp_path / "run.rrd").write_bytes(b"kept")
    with pytest.raises(SaveRefused, match="exists: tick \\*\\*Overwrite\\*\\*"):
        recording_path(tmp_path, "run.rrd")
    assert recording_path(tmp_path, "run.rrd", overwrite=True) == tmp_path / "run.rrd"
    (tmp_path / "link.rrd").symlink_to(tmp_path.parent / "elsewhere.rrd")
    with pytest.raises(SaveRefused, match="symbolic link"):
        recording_path(tmp_path, "link.rrd", overwrite=True)


def test_loopback_hosts():
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.5") and not is_loopback("my-host")


# ---------------------------------------------------------------------------- the app, in this process


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    folder = tmp_path_factory.mktemp("recordings")
    scene = SCENES / "dresser.json"
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = App(
        server, {scene.name: scene}, scene.name, prepare(load_scene(scene)), Options(samples=2, steps=2), 64,
        recordings_dir=folder,
    )  # fmt: skip
    yield app, f"http://127.0.0.1:{port}", folder
    server.stop()


@needs_chromium
def test_a_browser_saves_only_inside_the_folder_and_downloads(served, browser, tmp_path):
    app, url, folder = served
    panel = app.run_panel
    page = open_page(browser, url)
    page.get_by_role("button", name="Run").click()
    page.get_by_text("done in").wait_for(timeout=RUN_TIMEOUT * 1000)
    # the name the app proposes for the scene is saved as it is, inside the folder
    assert panel.controls.record_path.value == "dresser.rrd"
    page.get_by_role("button", name="Save recording").click()
    page.get_by_text(re.compile("Saved .*dresser.rrd")).wait_for()
    assert [p.name for p in folder.iterdir()] == ["dresser.rrd"]
    outside = tmp_path / "outside.rrd"
    before = set(os.listdir(folder.parent))
    for name, words in [
        (str(outside), "is a path"),
        ("../x.rrd", "is a path"),
        ("a/b.rrd", "is a path"),
        ("x\x00.rrd", "control characters"),
    ]:
        panel.loop.call(lambda name=name: setattr(panel.controls.record_path, "value", name))
        page.get_by_role("button", name="Save recording").click()
        page.get_by_text(re.compile(f"Saving refused:.*{words}")).wait_for()
        panel.loop.call(lambda: setattr(panel.controls.message, "content", ""))
    assert not outside.exists() and set(os.listdir(folder.parent)) == before
    assert [p.name for p in folder.iterdir()] == ["dresser.rrd"]
    # a plain name is saved there; pressing Save again keeps the file until Overwrite is ticked
    panel.loop.call(lambda: setattr(panel.controls.record_path, "value", "first try"))
    page.get_by_role("button", name="Save recording").click()
    page.get_by_text(re.compile("Saved .*first_try.rrd")).wait_for()
    saved = folder / "first_try.rrd"
    assert list(RrdReader(saved).stream()) and sorted(p.name for p in folder.iterdir()) == [
        "dresser.rrd",
        "first_try.rrd",
    ]
    size = saved.stat().st_size
    page.get_by_role("button", name="Save recording").click()
    page.get_by_text(re.compile("Saving refused:.*exists")).wait_for()
    assert saved.stat().st_size == size
    # the download reaches the browser as a file, and writes nothing into the folder
    with page.expect_download(timeout=RUN_TIMEOUT * 1000) as event:
        page.get_by_role("button", name="Download recording").click()
    download = event.value
    got = tmp_path / download.suggested_filename
    download.save_as(got)
    assert download.suggested_filename == "dresser_gpd_seed0.rrd" and list(RrdReader(got).stream())
    assert sorted(p.name for p in folder.iterdir()) == ["dresser.rrd", "first_try.rrd"]
    page.close()


def test_listening_beyond_this_machine_warns_once(tmp_path):
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, str(ROOT / "app.py"), "--host", "0.0.0.0", "--port", str(port)],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = threading.Timer(START_TIMEOUT, process.kill)  # a hung start fails instead of hanging
    deadline.start()
    try:
        shown = next((line for line in process.stdout if "showing" in line), None)  # the warning comes first
    finally:
        deadline.cancel()
        process.terminate()
        _, errors = process.communicate(timeout=START_TIMEOUT)
    assert shown is not None, errors
    warnings = [line for line in errors.splitlines() if "warning: listening" in line]
    assert len(warnings) == 1 and "listening on 0.0.0.0: anyone who can reach port" in warnings[0], errors
    assert "recordings/" in warnings[0]
