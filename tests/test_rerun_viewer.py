"""A recording opened in Rerun's own viewer: what a person sees, not just what the file holds.

The venv's ``rerun`` CLI serves the web viewer and the file; headless Chromium renders it
with software WebGL (SwiftShader). The 3D view of the app's recording is compared with
that of a recording holding only the world (obstacles, robot, goal): the dresser must draw,
the diffusion and stitching layers too, and no view may carry a red reports badge (an entity it
cannot place, e.g. "No transform path ... to the view's target frame"). The app's
screenshot is kept as ``docs/rerun.png`` for the README.
"""

from __future__ import annotations

import contextlib
import io
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import CHROMIUM, CHROMIUM_ARGS
from utils import free_port

ROOT = Path(__file__).resolve().parents[1]
RERUN = Path(sys.executable).with_name("rerun")
# The viewer needs WebGL 2; without a GPU Chromium gives it only through SwiftShader, which it
# enables for web content only when asked (--disable-gpu then still leaves WebGL on).
VIEWER_ARGS = [*CHROMIUM_ARGS, "--enable-unsafe-swiftshader"]
VIEWPORT = {"width": 1280, "height": 720}
# The blueprint puts the 3D view on the left 3/5 of the window; this box lies inside its drawing area
# (below its title bar, above the time panel).
VIEW_3D = (8, 70, 750, 640)  # left, top, right, bottom in pixels
BADGE = (236, 0, 79)  # the viewer's red reports badge in a view's title bar
LOAD_TIMEOUT = 420.0  # s: the first frame compiles the viewer's shaders in software, minutes on a busy 2-core VM

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not CHROMIUM.exists(), reason=f"{CHROMIUM} is missing (apt-get install chromium)"),
    pytest.mark.skipif(not RERUN.exists(), reason=f"{RERUN} is missing (rerun-sdk installs the rerun CLI)"),
]


def listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


@contextlib.contextmanager
def web_viewer(rrd: Path, log: Path) -> Iterator[str]:
    """``rerun --web-viewer`` serving ``rrd``; yields the viewer's URL and always stops the server."""
    http, grpc = free_port(), free_port()
    with open(log, "w") as out:
        # BROWSER=true: the CLI would open the page in a desktop browser; the test opens it itself.
        # A session of its own: the venv's `rerun` is a Python script that starts the viewer binary as a
        # child, which must be stopped too.
        server = subprocess.Popen(
            [
                str(RERUN),
                "--web-viewer",
                "--renderer",
                "webgl",
                "--web-viewer-port",
                str(http),
                "--port",
                str(grpc),
                str(rrd),
            ],
            stdout=out,
            stderr=subprocess.STDOUT,
            env={**os.environ, "BROWSER": "true"},
            start_new_session=True,
        )
    try:
        deadline = time.monotonic() + 60
        while not (listening(http) and listening(grpc)):
            assert server.poll() is None, f"rerun exited with {server.returncode}: {log.read_text()}"
            assert time.monotonic() < deadline, f"rerun did not start serving: {log.read_text()}"
            time.sleep(0.2)
        yield f"http://127.0.0.1:{http}?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Fproxy&renderer=webgl"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(server.pid, signal.SIGTERM)
        try:
            server.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(server.pid, signal.SIGKILL)
            server.wait()


def only_local(route) -> None:
    """The viewer's welcome page fetches examples from the internet; nothing outside this machine is reached."""
    host = route.request.url.split("/")[2].split(":")[0]
    if host in ("127.0.0.1", "localhost"):
        route.continue_()
    else:
        route.abort()


def settled_screenshot(browser, url: str) -> np.ndarray:
    """The viewer's page once the 3D view has drawn and stopped changing: (H, W, 3) uint8."""
    page = browser.new_page(viewport=VIEWPORT)
    try:
        page.route("**/*", only_local)
        page.goto(url)
        deadline, previous = time.monotonic() + LOAD_TIMEOUT, None
        while True:
            time.sleep(5)
            png = page.screenshot(timeout=LOAD_TIMEOUT * 1000)
            shot = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))
            view = crop(shot)
            # Settled: the view is not blank (still loading) and two shots 5 s apart agree.
            if view.std() > 5 and previous is not None and np.array_equal(view, previous):
                return shot
            assert time.monotonic() < deadline, "the viewer did not settle"
            previous = view
    finally:
        page.close()


def crop(shot: np.ndarray) -> np.ndarray:
    left, top, right, bottom = VIEW_3D
    return shot[top:bottom, left:right]


def wood_fraction(view: np.ndarray) -> float:
    """The share of pixels in the dresser's colour (196, 168, 132), lit or shaded: r > g > b, neither grey
    (the robot, the background) nor a saturated path colour."""
    r, g, b = np.moveaxis(view.astype(int), -1, 0)
    return float(((r > g + 8) & (g > b + 8) & (r - b > 35) & (r - b < 120)).mean())


def path_fraction(view: np.ndarray) -> float:
    """The share of strongly saturated pixels: the guide, cost, stitching and plan colours (the dresser,
    the robot and the background are pale or grey)."""
    view = view.astype(int)
    return float((view.max(axis=-1) - view.min(axis=-1) > 120).mean())


def badge_pixels(shot: np.ndarray) -> int:
    """Pixels of the red reports badge outside the 3D drawing area (where a red path could match it)."""
    left, top, right, bottom = VIEW_3D
    outside = np.ones(shot.shape[:2], bool)
    outside[top:bottom, left:right] = False
    return int((np.all(shot == BADGE, axis=-1) & outside).sum())


@pytest.fixture(scope="module")
def recordings(tmp_path_factory) -> dict[str, Path]:
    """The app's recording of a short run on the dresser, and one of the same world with no run in it."""
    from gpd_viz.costs import PRESETS
    from gpd_viz.planners import Context
    from gpd_viz.scene import load_scene
    from gpd_viz.viz.recorder import Recorder

    folder = tmp_path_factory.mktemp("viewer")
    run = folder / "dresser.rrd"
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "app.py"),
            "--scene",
            str(ROOT / "scenes" / "dresser.json"),
            "--record",
            str(run),
            "--headless",
            "--samples",
            "8",
            "--steps",
            "16",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode in (0, 1), result.stderr  # 1: recorded, but stitching found no path
    world = folder / "world.rrd"
    context = Context.build(load_scene(ROOT / "scenes" / "dresser.json"))
    try:
        Recorder(world, context, PRESETS["1g"]).close()
    finally:
        context.close()
    return {"run": run, "world": world}


def test_the_viewer_draws_every_layer_without_reports(recordings, tmp_path):
    from playwright.sync_api import sync_playwright

    shots = {}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=VIEWER_ARGS)
        try:
            for name, rrd in recordings.items():
                with web_viewer(rrd, tmp_path / f"{name}.log") as url:
                    shots[name] = settled_screenshot(browser, url)
                Image.fromarray(shots[name]).save(tmp_path / f"{name}.png")
        finally:
            browser.close()
    for name, shot in shots.items():
        assert badge_pixels(shot) == 0, f"{name}: a view reports a problem (red badge); see {tmp_path / name}.png"
    # The world alone draws the dresser, not just the robot: its boxes' colour fills part of the view.
    assert wood_fraction(crop(shots["world"])) > 0.03, "the dresser does not show in the 3D view"
    # The run adds the samples' paths, control polygons, stitching and plan: saturated, unlit lines, where the
    # world alone has only the goal's dot and label (the camera frames each recording's own bounds).
    run, world = path_fraction(crop(shots["run"])), path_fraction(crop(shots["world"]))
    assert run > 0.004 and run > 3 * world, f"path colours cover {run:.2%} of the 3D view, {world:.2%} without the run"
    Image.fromarray(shots["run"]).save(ROOT / "docs" / "rerun.png", optimize=True)
