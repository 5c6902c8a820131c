"""What the app shows is what the planner has, and one thread draws it.

The app runs in this process (the same :class:`~gpd_viz.viz.app.App` as ``app.py``), so the
tests can read the server's state and catch every thread's exception
(``threading.excepthook``) and every line on stderr, while real Chromium tabs drive it:
pybullet's verdict in the readout, the stitch message for a final sample that is already
free, and scene switches during a run and during **Play** with two clients connected.
"""

from __future__ import annotations

import json
import re
import shutil
import threading
import time
from collections import Counter

import numpy as np
import pytest
import viser

from conftest import SCENES
from gpd_viz.planners import Context, Options
from gpd_viz.scene import load_scene
from gpd_viz.viz import run_panel
from gpd_viz.viz.app import App
from gpd_viz.viz.controls import MAX_LATE_UPDATES
from gpd_viz.viz.scene_view import prepare
from utils import RUN_TIMEOUT, SMALL_VIEWPORT, choose, free_port, needs_chromium, open_page, shown_joints, wait_until

SAMPLES = 8  # per guide
STEP_DELAY_S = 1.0  # added to each step of the run that a switch interrupts: it lasts a minute or more


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("state_scenes")
    for name in ("dresser.json", "tabletop.json"):
        shutil.copy(SCENES / name, folder / name)
    # The dresser's start and goal in an empty room: every sample is free, nothing to stitch.
    dresser = json.loads((SCENES / "dresser.json").read_text())
    (folder / "open.json").write_text(json.dumps({**dresser, "name": "open room", "obstacles": []}))
    return folder


class Senders:
    """Which threads queue the server's messages (for every client) while a test runs."""

    def __init__(self, server: viser.ViserServer):
        self.threads: Counter[str] = Counter()
        websock = server._websock_server
        send = websock.queue_message

        def queue_message(message) -> None:
            self.threads[threading.current_thread().name] += 1
            send(message)

        websock.queue_message = queue_message

    def not_drawing(self) -> dict[str, int]:
        """Messages from our threads other than the draw loop: the worker, the play thread, viser's
        callback pool (viser's own event loop only relays what clients sent, and is left out)."""
        return {
            name: n
            for name, n in self.threads.items()
            if name.startswith(("gpd-", "ThreadPoolExecutor")) and name != "gpd-draw"
        }


@pytest.fixture(scope="module")
def served(scenes):
    choices = {path.name: path for path in sorted(scenes.glob("*.json"))}
    prepared = prepare(load_scene(choices["dresser.json"]))
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = App(server, choices, "dresser.json", prepared, Options(samples=SAMPLES), 64)
    senders = Senders(server)
    yield app, f"http://127.0.0.1:{port}", senders
    app.close()
    server.stop()


@pytest.fixture
def clean(capfd):
    """Fails the test if any thread raised or anything drew a failure on stderr."""
    raised = []
    previous = threading.excepthook
    threading.excepthook = lambda args: raised.append(f"{args.thread.name}: {args.exc_type.__name__}: {args.exc_value}")
    yield
    threading.excepthook = previous
    err = capfd.readouterr().err
    assert raised == [], raised
    assert "Traceback" not in err and "failed" not in err, err


@pytest.fixture(scope="module")
def pages(browser, served):  # noqa: F811
    _, url, _ = served
    first, second = open_page(browser, url), open_page(browser, url, SMALL_VIEWPORT)
    yield first, second
    first.close()
    second.close()


def show_scene(app: App, pages, label: str, name: str) -> None:
    """Pick a scene in the second tab; both tabs show it."""
    pages[1].bring_to_front()  # a background tab draws no frames, and a click waits for one
    choose(pages[1], "Scene", label)
    for page in pages:
        page.get_by_text(f"{name} ({label})").wait_for()
        page.get_by_text("No run yet").wait_for()
    assert app.prepared.scene.name == name


def run_in(page, app: App) -> None:
    page.bring_to_front()
    page.get_by_role("button", name="Run").click()
    page.get_by_text("done in").wait_for(timeout=RUN_TIMEOUT * 1000)
    wait_until(lambda: app.run_panel.exact is not None, "the exact verdict")


def pybullet_passes(scene_path, samples: np.ndarray) -> list[bool]:
    """The exact checker's verdict path by path, in its own pybullet world."""
    with Context.build(load_scene(scene_path)) as context:
        return [context.exact.check_path(q).valid for q in samples]


@needs_chromium
@pytest.mark.slow
def test_readout_gives_pybullets_verdict_beside_the_spheres(served, pages, scenes, clean):
    app, _, _ = served
    first, second = pages
    run_in(first, app)
    panel = app.run_panel
    final = panel.history.steps[-1]
    passes = pybullet_passes(scenes / "dresser.json", final.q.flatten(0, 1).double().numpy())
    free_spheres = int((~final.colliding).sum())
    assert panel.exact.ravel().tolist() == passes
    n = len(passes)
    summary = f"{free_spheres} of {n} samples collision-free (sphere model); **{sum(passes)} of {n} pass pybullet**"
    assert summary in panel.controls.message.content
    for page in pages:
        page.get_by_text(re.compile(rf"{sum(passes)} of {n} pass pybullet")).wait_for()
        page.get_by_text("Step t = 0 ").wait_for()
        page.get_by_text(
            f"Final samples free: {free_spheres} of {n} by the sphere model, {sum(passes)} by pybullet"
        ).wait_for()
    readout = panel.controls.readout.content
    assert "| guide | min cost | mean cost | colliding (spheres) | free (pybullet) |" in readout
    assert re.search(
        rf"\| swept-3cm \| [^|]+ \| [^|]+ \| {n - free_spheres} / {n} \| {sum(passes)} / {n} \|", readout
    ), readout
    # A step before the last: no verdict there (pybullet judged the final samples only).
    slider = first.locator('[role=slider][aria-valuemax="64"]').first
    slider.focus()
    slider.press("ArrowRight")
    second.get_by_text("Step t = 1 ").wait_for()
    assert "pybullet" not in panel.controls.readout.content


@needs_chromium
@pytest.mark.slow
def test_a_free_final_sample_is_kept_and_the_message_says_so(served, pages, scenes, clean):
    app, _, _ = served
    show_scene(app, pages, "open.json", "open room")
    run_in(pages[0], app)
    assert app.run_panel.exact.all()  # nothing in the way
    pages[1].get_by_role("button", name="Stitch").click()
    for page in pages:
        page.get_by_text("Nothing to stitch:", exact=True).wait_for(timeout=RUN_TIMEOUT * 1000)
    message = app.run_panel.controls.message.content
    assert re.search(
        r"the best final sample \(guide 1 sample \d+\) is collision-free under pybullet, kept as it "
        r"is \(50 waypoints, \d+\.\d s\)",
        message,
    ), message
    assert "segments" not in message
    path = app.run_panel.chosen_path()
    assert any(np.array_equal(path, q) for q in app.run_panel.history.steps[-1].q.flatten(0, 1).double().numpy())
    show_scene(app, pages, "dresser.json", "dresser")


@needs_chromium
@pytest.mark.slow
def test_scene_switch_during_a_run_with_two_clients(served, pages, monkeypatch, clean):
    app, _, senders = served
    panel = app.run_panel
    show_scene(app, pages, "tabletop.json", "tabletop")
    senders.threads.clear()
    # The real planner, each step held back: a run of 64 steps lasts over a minute, so the switch
    # comes while it streams however fast the machine is.
    planner_steps = run_panel.diffusion_steps

    def slowed(*args, **kwargs):
        steps = planner_steps(*args, **kwargs)
        while True:
            try:
                step = next(steps)
            except StopIteration as done:
                return done.value
            time.sleep(STEP_DELAY_S)
            yield step

    monkeypatch.setattr(run_panel, "diffusion_steps", slowed)
    pages[0].bring_to_front()
    pages[0].get_by_role("button", name="Run").click()
    wait_until(lambda: panel.history is not None and len(panel.history) >= 3, "the run's first steps")
    running = panel.history
    show_scene(app, pages, "dresser.json", "dresser")
    assert not running.finished, "the run ended before the switch"
    monkeypatch.setattr(run_panel, "diffusion_steps", planner_steps)
    assert panel.history is None and panel.exact is None
    time.sleep(2 * run_panel.LIVE_DRAW_INTERVAL)  # anything the old run still had queued is drawn by now
    for page in pages:
        assert page.get_by_text("Step t =").count() == 0  # the old run left no readout
        assert page.get_by_text("done in").count() == 0
    assert not [name for name in app._server.scene._handle_from_node_name if name.startswith("/run_")]
    np.testing.assert_allclose(shown_joints(app.scene_view.robot), app.prepared.scene.start, atol=1e-5)
    np.testing.assert_allclose(shown_joints(app.scene_view.goal_robot), app.prepared.goal_joints, atol=1e-5)
    # The new scene plans as usual, from either tab.
    run_in(pages[1], app)
    pages[0].get_by_text("done in").wait_for()
    assert senders.not_drawing() == {}, senders.threads


@needs_chromium
@pytest.mark.slow
def test_scene_switch_during_play_with_two_clients(served, pages, monkeypatch, clean):
    app, _, senders = served
    panel = app.run_panel
    if panel.history is None or panel.exact is None:
        run_in(pages[0], app)
    monkeypatch.setattr(run_panel, "PLAY_SECONDS", 60.0)  # the switch surely comes in the middle of it
    senders.threads.clear()
    start = np.asarray(app.prepared.scene.start)
    pages[0].bring_to_front()
    pages[0].get_by_role("button", name="Play").click()
    wait_until(lambda: panel.playing, "Play")
    wait_until(lambda: not np.allclose(shown_joints(app.scene_view.robot), start, atol=1e-3), "the robot to move")
    label, name = ("dresser.json", "dresser") if app.prepared.scene.name != "dresser" else ("tabletop.json", "tabletop")
    show_scene(app, pages, label, name)
    assert not panel.playing
    new_start = np.asarray(app.prepared.scene.start)
    for _ in range(5):  # the animation is over: the robot stays at the new scene's start
        np.testing.assert_allclose(shown_joints(app.scene_view.robot), new_start, atol=1e-5)
        time.sleep(0.3)
    assert senders.not_drawing() == {}, senders.threads


@needs_chromium
@pytest.mark.slow
def test_the_sampler_levers_come_from_the_page_within_their_bounds(served, pages, clean):
    """A browser may send any number: the run takes the levers clamped to the controls' bounds."""
    app, _, _ = served
    page = pages[0]
    page.bring_to_front()
    controls = app.run_panel.controls
    try:
        page.get_by_label("Late updates", exact=True).fill("99")
        page.get_by_label("Refine steps", exact=True).fill("-5")
        wait_until(lambda: controls.late_updates.value != 1 and controls.refine_steps.value != 32, "the new levers")
        run_in(page, app)
        options = app.run_panel.run_options
        assert (options.late_updates, options.refine_steps) == (MAX_LATE_UPDATES, 0)
    finally:
        controls.late_updates.value, controls.refine_steps.value = 1, 32
