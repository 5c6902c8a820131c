"""Two runs compared in the page: an earlier run drawn in teal beside the one on show, at the same step, and a
readout of both (the app in this process, so the test reads what the server drew)."""

from __future__ import annotations

import numpy as np
import pytest
import viser

from conftest import SCENES
from gpd_viz.planners import Options
from gpd_viz.scene import load_scene
from gpd_viz.viz.app import App
from gpd_viz.viz.compare import NONE
from gpd_viz.viz.run_view import COMPARED_COLOR, drawn_waypoints, polylines
from gpd_viz.viz.scene_view import prepare
from utils import (
    RUN_TIMEOUT,
    choose,
    components,
    free_port,
    needs_chromium,
    open_page,
    pixels,
    steps_per_entity,
    wait_until,
)

SAMPLES = 4


def teal_pixels(png: bytes) -> int:
    """Pixels of the compared run's best path (its light paths share their colours with too much else)."""
    return int((np.abs(pixels(png) - np.array(COMPARED_COLOR)).max(axis=-1) < 30).sum())


def run_with_seed(page, app: App, seed: int, number: int) -> None:
    page.get_by_label("Seed", exact=True).fill(str(seed))
    page.get_by_label("Seed", exact=True).press("Enter")
    page.get_by_role("button", name="Run").click()
    page.get_by_text(f"(run {number}) done in").first.wait_for(timeout=RUN_TIMEOUT * 1000)
    wait_until(lambda: app.run_panel.exact is not None, "the exact verdict")


@needs_chromium
@pytest.mark.slow
def test_an_earlier_run_is_drawn_beside_the_one_on_show_at_the_same_step(browser, tmp_path):
    scenes = {name: SCENES / name for name in ("dresser.json", "cubby.json")}
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    try:
        prepared = prepare(load_scene(scenes["dresser.json"]))
        app = App(server, scenes, "dresser.json", prepared, Options(SAMPLES), 64, recordings_dir=tmp_path)
        page = open_page(browser, f"http://127.0.0.1:{port}", {"width": 1100, "height": 720})
        panel, controls = app.run_panel, app.run_panel.controls
        run_with_seed(page, app, 0, 1)
        first = panel.history
        assert controls.compare.options == (NONE,)  # the run on show is not offered against itself
        page.get_by_text("Finish two runs on this scene to compare them.").wait_for()
        run_with_seed(page, app, 1, 2)
        label = f"run 1: gpd, seed 0, {SAMPLES} samples, scale 1, T 64"
        assert controls.compare.options == (NONE, label)
        page.wait_for_timeout(2000)
        before = teal_pixels(page.screenshot())
        choose(page, "Compare with", label)
        page.get_by_text("Run 2 against run 1").wait_for()
        page.wait_for_timeout(3000)  # the teal paths drawn
        after = teal_pixels(page.screenshot())
        assert before < 20 and after - before > 50, (before, after)  # 0 before and 104 after in one CI run
        readout = controls.compare_text.content
        assert f"| what | gpd, seed 1, {SAMPLES} samples, scale 1, T 64 | gpd, seed 0, {SAMPLES} samples" in readout
        verdicts = [f"{int(run.exact.sum())} / {SAMPLES}" for run in (panel._shelf.find(panel.history),)]
        verdicts.append(f"{int(panel._shelf.find(first).exact.sum())} / {SAMPLES}")
        assert f"| final samples free (pybullet) | {verdicts[0]} | {verdicts[1]} |" in readout
        assert "| min cost at t, swept-3cm |" in readout and "| time to the last step |" in readout
        # Linked steps: scrubbing the run on show moves the compared run to the same t.
        slider = page.locator('[role=slider][aria-valuemax="64"]').first
        slider.focus()
        for _ in range(5):
            slider.press("ArrowRight")
        page.get_by_text("at t = 5 and t = 5").wait_for()
        paths, best = panel.run_view._compared
        frame = first.frame_at(5)
        wait_until(
            lambda: np.allclose(best.points, polylines(frame.paths[frame.best][drawn_waypoints(50)])), "run 1 at t = 5"
        )
        assert paths.visible and best.visible
        # Save writes the pair beside the run on show: run 2 and run 1, side by side in one recording.
        panel.loop.call(lambda: setattr(controls.record_path, "value", "pair"))
        page.get_by_role("button", name="Save recording").click()
        page.get_by_text("shows the two side by side").wait_for(timeout=RUN_TIMEOUT * 1000)
        assert sorted(p.name for p in tmp_path.iterdir()) == ["pair.rrd", "pair_vs_run1.rrd"]
        steps = steps_per_entity(tmp_path / "pair_vs_run1.rrd")
        assert (
            steps["/world/run_1/diffusion/trajectories"]
            == steps["/world/run_2/diffusion/trajectories"]
            == set(range(65))
        )
        (plan,) = components(tmp_path / "pair_vs_run1.rrd")["/world/run_1/plan"]["LineStrips3D:strips"]
        final = first.frame_at(0)
        np.testing.assert_allclose(np.array(plan[0]), final.paths[final.best], atol=1e-5)  # run 1's best path
        # A scene switch forgets the runs: their paths are another problem's.
        choose(page, "Scene", "cubby.json")
        page.get_by_text("No run yet").wait_for()
        assert controls.compare.options == (NONE,) and not best.visible
        page.close()
        app.close()
    finally:
        server.stop()
