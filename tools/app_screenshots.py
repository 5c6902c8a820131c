"""The docs' screenshots of the app at step t = 8, and after Stitch.

    python tools/app_screenshots.py --planner gpd --out docs/app_gpd_t8.png
    python tools/app_screenshots.py --planner gpd-7g --out docs/app_gpd7g_t8.png --stitched docs/app_gpd7g_stitched.png

Starts ``python app.py`` on ``scenes/dresser.json`` with 32 samples per guide, presses Run in headless
Chromium (1400 x 850), scrubs to t = 8 and takes the screenshot; with ``--stitched``, presses Stitch and
takes another once it is done.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from playwright.sync_api import sync_playwright

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests")]

from bench_app_memory import run_once, start  # noqa: E402

from conftest import CHROMIUM, CHROMIUM_ARGS  # noqa: E402
from utils import open_page  # noqa: E402

VIEWPORT = {"width": 1400, "height": 850}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--planner", default="gpd")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--stitched", type=Path, default=None, help="also after Stitch, to this file")
    parser.add_argument("--step", type=int, default=8)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as logs, sync_playwright() as pw:
        process, url = start(Path(logs), 32, ROOT / "scenes" / "dresser.json", args.planner)
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            page = open_page(browser, url, VIEWPORT)
            run_once(page, 1)
            slider = page.locator('[role=slider][aria-valuemax="64"]').first
            slider.focus()
            page.keyboard.press("Home")
            for _ in range(args.step):
                page.keyboard.press("ArrowRight")
            page.get_by_text(f"Step t = {args.step} ").wait_for()
            page.wait_for_timeout(4000)  # the scene update drawn
            page.screenshot(path=args.out)
            if args.stitched is not None:
                page.get_by_role("button", name="Stitch").click()
                page.get_by_text("Stitched").or_(page.get_by_text("Nothing to stitch")).first.wait_for(timeout=300_000)
                page.wait_for_timeout(4000)
                page.screenshot(path=args.stitched)
        finally:
            browser.close()
            process.terminate()
            process.wait(timeout=10)


if __name__ == "__main__":
    main()
