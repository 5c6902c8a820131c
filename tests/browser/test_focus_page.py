"""Focusing one sample in the app: only its layers change, and the readout gives its exact verdict.

The app runs in this process (as in tests/browser/test_app_state.py), so the viser scene's nodes are read
back while a real Chromium tab picks the sample. One app and one short run serve the module:
gpd-7g (7 guides) with 2 samples per guide and T = 4 on the dresser, whose start sits in a drawer,
so some final samples collide under pybullet and others pass.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import viser
from rerun.chunk import RrdReader

from conftest import SCENES
from gpd_viz.planners import Context, Options
from gpd_viz.scene import load_scene
from gpd_viz.viz import focus
from gpd_viz.viz.app import App
from gpd_viz.viz.history import StepFrame
from gpd_viz.viz.recorder import sample_entity
from gpd_viz.viz.run_view import DIM_COLOR, FOCUS_COLOR, cost_colors, drawn_waypoints, guide_color, polylines
from gpd_viz.viz.scene_view import prepare
from utils import RUN_TIMEOUT, choose, free_port, needs_chromium, open_page, shown_joints, wait_until

SAMPLES, STEPS = 2, 4


@pytest.fixture(scope="module")
def served():
    scene = SCENES / "dresser.json"
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    options = Options(samples=SAMPLES, steps=STEPS)
    app = App(server, {scene.name: scene}, scene.name, prepare(load_scene(scene)), options, 64, "gpd-7g")
    yield app, f"http://127.0.0.1:{port}"
    app.close()
    server.stop()


@pytest.fixture(scope="module")
def page(browser, served):
    """One tab, after one finished run with pybullet's verdict in."""
    app, url = served
    page = open_page(browser, url)
    page.get_by_role("button", name="Run").click()
    page.get_by_text("done in").wait_for(timeout=RUN_TIMEOUT * 1000)
    wait_until(lambda: app.run_panel.exact is not None, "the exact verdict")
    yield page
    page.close()


@pytest.fixture(scope="module")
def verdicts(served, page):
    """pybullet's verdict on every final sample, path by path, in a pybullet world of the test's own."""
    app, _ = served
    final = app.run_panel.history.steps[-1].q.double().numpy()
    with Context.build(load_scene(SCENES / "dresser.json")) as context:
        return {(g, n): context.exact.check_path(final[g, n]) for g in range(final.shape[0]) for n in range(SAMPLES)}


def drawn(app: App) -> tuple[StepFrame, dict[str, viser.SceneNodeHandle]]:
    panel = app.run_panel
    return panel.history.frame_at(int(panel.controls.step_slider.value)), panel.run_view.layers


def focus_on(page, app: App, sample: tuple[int, int]) -> None:
    """Wait until the app draws ``sample`` alone and its readout has pybullet's word on it."""
    g, n = sample
    page.get_by_text(f"Focus: guide {g + 1} ").wait_for()
    page.get_by_text("pybullet at step 0: ").wait_for()
    wait_until(lambda: app.run_panel.focus == sample and drawn(app)[1]["focused"].visible, "the focused sample")
    wait_until(lambda: "checking" not in app.run_panel.controls.focus_text.content, "the focused verdict")


def assert_only(app: App, sample: tuple[int, int]) -> None:
    """The control polygon, path and arrows on show are ``sample``'s; the other paths are grey, the best hidden."""
    frame, layers = drawn(app)
    g, n = sample
    np.testing.assert_allclose(layers["control_polygons"].points, polylines(frame.control[g, n]), atol=1e-6)
    # viser sends point clouds as float16
    np.testing.assert_allclose(layers["control_points"].points, frame.control[g, n], atol=1e-3)
    assert (layers["control_points"].colors == guide_color(g)).all()
    focused = layers["focused"]
    assert focused.visible
    np.testing.assert_allclose(focused.points, polylines(frame.paths[g, n]), atol=1e-6)
    assert (np.asarray(focused.colors).reshape(-1, 3) == FOCUS_COLOR).all()
    paths = layers["trajectories"]  # every sample's path, dimmed
    assert paths.visible and (paths.colors == DIM_COLOR).all()
    np.testing.assert_allclose(paths.points, polylines(frame.paths[:, :, drawn_waypoints(50)]), atol=1e-6)
    assert not layers["best"].visible
    for i in range(frame.cost.shape[0]):
        arrows = layers[f"gradients/{i}"]
        assert arrows.visible == (i == g), f"guide {i}'s arrows"
    arrows = layers[f"gradients/{g}"].points
    np.testing.assert_allclose(arrows[:, 0], frame.arrow_from[g, n], atol=1e-6)  # this sample's ten, no others


def expected_verdict(verdict, path) -> str:
    if verdict.valid:
        return "pybullet at step 0: passes (collision-free along the path, within limits)"
    return f"pybullet at step 0: fails {focus.collision_place(verdict, path)}: {verdict.reason}."


@needs_chromium
@pytest.mark.slow
def test_a_numbered_sample_is_drawn_alone_with_its_verdict(served, page, verdicts):
    app, _ = served
    panel = app.run_panel
    passing = [sample for sample, verdict in verdicts.items() if verdict.valid]
    assert passing and len(passing) < len(verdicts), "the run should have free and colliding samples"
    # The box starts at 0 and the page sends no update for a number it already shows: a sample numbered above 0.
    sample = next(s for s in passing if s != (0, 0))
    number = sample[0] * SAMPLES + sample[1]
    page.get_by_role("textbox", name="Sample #").fill(str(number))  # the choice becomes "sample #" by itself
    focus_on(page, app, sample)
    assert panel.controls.focus.value == "sample #"
    assert_only(app, sample)
    text = panel.controls.focus_text.content
    assert f"**Focus: guide {sample[0] + 1} ({panel.history.guides[sample[0]].name}) sample {sample[1]}**" in text
    page.get_by_text(expected_verdict(verdicts[sample], None)).wait_for()
    # The ghost rides this sample at the Waypoint slider's waypoint.
    waypoint = int(panel.controls.waypoint.value)
    final = panel.history.sample_path(0, *sample)
    np.testing.assert_allclose(shown_joints(panel.run_view.ghost), final[waypoint], atol=1e-5)
    # Another number, the choice already "sample #": that sample instead.
    other = (sample[0], 1 - sample[1])
    page.get_by_role("textbox", name="Sample #").fill(str(other[0] * SAMPLES + other[1]))
    focus_on(page, app, other)
    assert_only(app, other)


@needs_chromium
@pytest.mark.slow
def test_first_colliding_puts_the_ghost_at_its_collision_and_holds_over_the_steps(served, page, verdicts):
    app, _ = served
    panel = app.run_panel
    sample = min(s for s, verdict in verdicts.items() if not verdict.valid)  # guide by guide, as numbered
    choose(page, "Focus", "first colliding")
    focus_on(page, app, sample)
    assert_only(app, sample)
    verdict = verdicts[sample]
    final = panel.history.sample_path(0, *sample)
    page.get_by_text(expected_verdict(verdict, final)).wait_for()
    wait_until(lambda: int(panel.controls.waypoint.value) == verdict.waypoint, "Waypoint at the collision")
    wait_until(
        lambda: np.allclose(shown_joints(panel.run_view.ghost), verdict.config, atol=1e-5), "the ghost at the collision"
    )
    # The plot: this sample's cost over the steps, beside its guide's min.
    steps, cost = panel.history.sample_series(*sample)
    plotted = panel.controls.focus_plot.data
    np.testing.assert_array_equal(plotted[0], np.arange(STEPS, -1, -1))
    np.testing.assert_allclose(plotted[1], np.log10(1 + cost), rtol=1e-6)
    np.testing.assert_allclose(plotted[2], np.log10(1 + panel.history.cost_series()[1][sample[0]]), rtol=1e-6)
    assert panel.controls.focus_plot.visible
    # Scrubbing keeps the sample, now at that step.
    slider = page.locator(f'[role=slider][aria-valuemax="{STEPS}"]').first
    slider.focus()
    slider.press("ArrowRight")
    slider.press("ArrowRight")
    page.get_by_text("Step t = 2: cost").wait_for()
    wait_until(lambda: drawn(app)[0].t == 2, "step 2 on show")
    assert panel.focus == sample
    assert_only(app, sample)
    np.testing.assert_allclose(
        shown_joints(panel.run_view.ghost), panel.history.sample_path(2, *sample)[verdict.waypoint], atol=1e-5
    )
    slider.press("Home")  # back to step 0 for the next test
    page.get_by_text("Step t = 0: cost").wait_for()


@needs_chromium
@pytest.mark.slow
def test_save_shows_the_focused_sample_and_all_brings_the_batch_back(served, page, tmp_path):
    app, _ = served
    panel = app.run_panel
    choose(page, "Focus", "worst")
    final = panel.history.frames[-1]
    g, n = np.unravel_index(np.argmax(final.colliding * (1 + final.cost.max()) + final.cost), final.cost.shape)
    focus_on(page, app, (g, n))
    assert_only(app, (g, n))
    out = tmp_path / "focused.rrd"
    panel.recordings_dir = tmp_path
    panel.loop.call(lambda: setattr(panel.controls.record_path, "value", out.name))
    page.get_by_role("button", name="Save recording").click()
    page.get_by_text(re.compile("Saved .*focused.rrd")).wait_for()
    shown = {}
    reader = RrdReader(out)
    (store,) = reader.blueprints()
    for chunk in reader.stream(store=store):
        batch = chunk.to_record_batch()
        if "EntityBehavior:visible" in batch.schema.names:
            entity = str(chunk.entity_path).split("/ViewContents/overrides/")[1].removesuffix("/visualizers")
            shown[entity] = batch.column("EntityBehavior:visible").to_pylist()[-1][0]
    guide = panel.history.guides[g]
    assert shown == {"world/samples": False, "world/diffusion": False, sample_entity(guide, n): True}, shown
    assert f"/{sample_entity(guide, n)}/trajectory" in {str(c.entity_path) for c in reader.stream()}
    # All samples again: the batch's layers as before any focus.
    choose(page, "Focus", "all")
    page.get_by_text("All samples on show").wait_for()
    wait_until(lambda: panel.focus is None and not drawn(app)[1]["focused"].visible, "all samples")
    frame, layers = drawn(app)
    np.testing.assert_allclose(layers["control_polygons"].points, polylines(frame.control), atol=1e-6)
    np.testing.assert_array_equal(layers["trajectories"].colors, cost_colors(frame.cost, len(drawn_waypoints(50)) - 1))
    assert layers["best"].visible
    assert all(layers[f"gradients/{i}"].visible for i in range(frame.cost.shape[0]))
    assert not panel.controls.focus_plot.visible
