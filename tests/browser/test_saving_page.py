"""Saving from a browser is safe when the app is shared: one folder, plain names, nothing overwritten unasked,
downloads.

Whatever a browser sends is untrusted input. The app runs in this process, a real Chromium tab types names
into *Recording file* and presses the buttons, and the disk is read back afterwards.
"""

from __future__ import annotations

import os
import re

import pytest
import viser
from rerun.chunk import RrdReader

from conftest import SCENES
from gpd_viz.planners import Options
from gpd_viz.scene import load_scene
from gpd_viz.viz.app import App
from gpd_viz.viz.scene_view import prepare
from utils import RUN_TIMEOUT, free_port, needs_chromium, open_page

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
    app.close()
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
