"""The app's two speed figures: scrub latency to a real browser, and a live run's cost over the bare planner.

    python tools/bench_app.py --planner gpd-7g --samples 32 --repeats 1   # scrub latency for 7 x 32
    python tools/bench_app.py --planner gpd --samples 32 --repeats 3      # app run vs bare planner

The app runs in this process (the same App as ``app.py``) with a headless Chromium
tab connected; the bare planner is ``diffusion_steps`` consumed with nothing drawn.
Runs alternate (bare, app, bare, app, ...) so machine load hits both alike; the first pair is
not counted, as it overlaps the page's loading (the browser and viser's sending of the scene
take both cores for several seconds after the tab connects). The scrub
latency is measured in the browser like ``tests/test_app_run.py`` does.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT), str(ROOT / "tests")]

import viser  # noqa: E402
from playwright.sync_api import sync_playwright  # noqa: E402

from gpd_viz.costs import PRESETS  # noqa: E402
from gpd_viz.planners import PLANNERS, Context, Options, diffusion_steps  # noqa: E402
from gpd_viz.scene import load_scene  # noqa: E402
from gpd_viz.viz.app import App  # noqa: E402
from gpd_viz.viz.scene_view import prepare  # noqa: E402
from test_app_browser import CHROMIUM, CHROMIUM_ARGS, free_port  # noqa: E402
from test_app_run import open_page, scrub_latencies  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", type=Path, default=ROOT / "scenes" / "dresser.json")
    parser.add_argument("--planner", default="gpd")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    options = Options(samples=args.samples)
    scene_path = args.scene
    prepared = prepare(load_scene(scene_path))
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = App(server, {scene_path.name: scene_path}, scene_path.name, prepared, options, 64, args.planner)
    panel = app.run_panel
    context = Context.build(prepared.scene)
    bare_s, app_s = [], []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        page = open_page(browser, f"http://127.0.0.1:{port}", {"width": 400, "height": 300})
        for repeat in range(args.repeats + 1):  # the first pair only warms up: the page is still loading
            t0 = time.perf_counter()
            for _step in diffusion_steps(PLANNERS[args.planner], context, options, PRESETS[PLANNERS[args.planner].preset]):
                pass
            bare_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            panel.run(step_only=False)
            while panel.history is None or not panel.history.finished:
                time.sleep(0.01)
            app_s.append(time.perf_counter() - t0)
            print(f"{'warm-up: ' if repeat == 0 else ''}bare {bare_s[-1]:.2f} s, app {app_s[-1]:.2f} s", flush=True)
        bare_s, app_s = bare_s[1:], app_s[1:]
        page.get_by_text("Step t = 0 ").wait_for()
        latencies = scrub_latencies(page, presses=20)
        browser.close()
    server.stop()
    ratio = statistics.median(app_s) / statistics.median(bare_s)
    print(f"{args.planner} x {args.samples}: bare median {statistics.median(bare_s):.2f} s, app median "
          f"{statistics.median(app_s):.2f} s, ratio {ratio:.2f}; scrub latency median "
          f"{statistics.median(latencies):.1f} ms, max {max(latencies):.1f} ms ({len(latencies)} scrubs)")


if __name__ == "__main__":
    main()
