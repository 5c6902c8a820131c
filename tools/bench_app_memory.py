"""The app's resident memory over an afternoon of runs, driven from a real browser.

    python tools/bench_app_memory.py                       # 100 gpd runs, 20 gpd-7g runs, scene switches
    python tools/bench_app_memory.py --gpd 10 --gpd7g 2    # a quick look

Starts ``python app.py`` as a user does, opens it in headless Chromium, and presses Run: first
``--gpd`` runs of gpd, then ``--gpd7g`` of gpd-7g, switching the scene every ``--switch-every``
runs (dresser, cubby, tabletop, in turn). After each run (the page shows "done in") it reads the
server's resident memory and prints it; at the end, the growth after the first run, which the app's
bound on kept runs should hold flat.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil
from playwright.sync_api import sync_playwright

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests")]

from conftest import CHROMIUM, CHROMIUM_ARGS  # noqa: E402
from utils import START_TIMEOUT, choose, free_port, open_page  # noqa: E402

SCENES = ("dresser.json", "cubby.json", "tabletop.json")
RUN_TIMEOUT_MS = 300_000


def start(logs: Path, samples: int, scene: Path = ROOT / "scenes" / SCENES[0], planner: str = "gpd"):
    """``python app.py`` on a free port, as a user starts it; (process, URL) once it serves."""
    port = free_port()
    out = (logs / "stdout.txt").open("w")
    process = subprocess.Popen(
        [
            sys.executable,
            str(ROOT / "app.py"),
            "--scene",
            str(scene),
            "--planner",
            planner,
            "--port",
            str(port),
            "--samples",
            str(samples),
            "--recordings-dir",
            str(logs / "recordings"),
        ],
        cwd=ROOT,
        stdout=out,
        stderr=subprocess.STDOUT,
    )
    deadline = time.monotonic() + START_TIMEOUT
    while "gpd_viz: showing" not in (logs / "stdout.txt").read_text():
        if process.poll() is not None or time.monotonic() > deadline:
            process.kill()
            raise SystemExit(f"app did not start: {(logs / 'stdout.txt').read_text()[-2000:]}")
        time.sleep(0.2)
    return process, f"http://127.0.0.1:{port}"


def rss_mb(process: subprocess.Popen) -> float:
    return psutil.Process(process.pid).memory_info().rss / 2**20


def run_once(page, number: int) -> float:
    """Press Run and wait until the page says run ``number`` is done; the seconds that took.

    The run's number, not a "Running" message, says which run is done: a busy page may render the
    start and the end of a short run in one frame."""
    t0 = time.perf_counter()
    page.get_by_role("button", name="Run").click()
    page.get_by_text(f"(run {number}) done in").first.wait_for(timeout=RUN_TIMEOUT_MS)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--gpd", type=int, default=100, help="gpd runs")
    parser.add_argument("--gpd7g", type=int, default=20, help="gpd-7g runs after them")
    parser.add_argument("--samples", type=int, default=32, help="samples per guide")
    parser.add_argument("--switch-every", type=int, default=10, help="runs between scene switches")
    args = parser.parse_args()

    plan = ["gpd"] * args.gpd + ["gpd-7g"] * args.gpd7g
    with tempfile.TemporaryDirectory() as logs, sync_playwright() as pw:
        process, url = start(Path(logs), args.samples)
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = open_page(browser, url, {"width": 1100, "height": 720})
            figures, planner, scene = [], None, 0
            for i, name in enumerate(plan):
                if i and i % args.switch_every == 0:
                    scene = (scene + 1) % len(SCENES)
                    choose(page, "Scene", SCENES[scene])
                    page.get_by_text(f"({SCENES[scene]})").first.wait_for()
                if name != planner:
                    choose(page, "Planner", name)
                    planner = name
                seconds = run_once(page, i + 1)
                figures.append(rss_mb(process))
                print(
                    f"run {i + 1:3d} {name:7s} {SCENES[scene]:14s} {seconds:5.1f} s  rss {figures[-1]:7.0f} MB",
                    flush=True,
                )
        finally:
            browser.close()
            process.terminate()
            process.wait(timeout=10)
    print(
        f"rss after run 1: {figures[0]:.0f} MB, after run {len(figures)}: {figures[-1]:.0f} MB, "
        f"growth {figures[-1] - figures[0]:+.0f} MB, peak {max(figures):.0f} MB"
    )


if __name__ == "__main__":
    main()
