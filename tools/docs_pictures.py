"""The docs' pictures of the app and of a recording in Rerun's viewer, taken in headless Chromium.

    python tools/docs_pictures.py                 # all of them, into docs/
    python tools/docs_pictures.py app rerun       # the README's two
    python tools/docs_pictures.py steps --out /tmp/pictures

- ``app``: ``app.png``, the README's screenshot: ``python app.py`` on the dresser with 4 samples per guide,
  Run, the step slider at t = 8, Stitch, at 1100 x 720.
- ``rerun``: ``rerun.png``: a headless recording of gpd on the dresser (8 samples, 16 steps) in Rerun's web
  viewer, once its 3D view has settled.
- ``steps``: ``app_gpd_t8.png``, ``app_gpd7g_t8.png`` and ``app_gpd7g_stitched.png``: gpd and gpd-7g with
  32 samples per guide at t = 8 (and gpd-7g after Stitch), at 1400 x 850.
- ``compare``: ``app_compare.png``: guidance scale 1 against 2 on the dresser (8 samples), compared at t = 8;
  ``rerun_pair.png``: the two saved as a pair (Save with a run in *Compare with*) in Rerun's web viewer.
- ``iiwa``: ``iiwa_app.png`` and ``iiwa_rerun.png``: the app and a recording, as ``app`` and ``rerun``, on
  ``scenes/iiwa_dresser.json`` with the iiwa's own prior.
"""

from __future__ import annotations

import argparse
import io
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from PIL import Image

from gpd_viz.viz.browser import SCREENSHOT_VIEWPORT, choose, chromium, open_page, run_once, scrub_to, start_app
from gpd_viz.viz.rerun_web import VIEWER_ARGS, settled_screenshot, web_viewer

ROOT = Path(__file__).resolve().parents[1]
DRESSER = ROOT / "scenes" / "dresser.json"
IIWA_DRESSER = ROOT / "scenes" / "iiwa_dresser.json"
STEPS_VIEWPORT = {"width": 1400, "height": 850}
STITCHED = "text=/Stitched:|Nothing to stitch:|Stitching failed:/"
STITCH_TIMEOUT_MS = 300_000


def save_png(png: bytes, out: Path) -> None:
    """A screenshot in 128 colours: the pictures live in git."""
    Image.open(io.BytesIO(png)).convert("RGB").quantize(128).save(out, optimize=True)
    print(f"wrote {out}")


def stitch(page) -> None:
    page.get_by_role("button", name="Stitch").click()
    page.locator(STITCHED).first.wait_for(timeout=STITCH_TIMEOUT_MS)
    page.wait_for_timeout(4000)  # the stitched path drawn


def dismiss_notice(page) -> None:
    notice = page.get_by_text("Software WebGL rendering detected")
    if notice.count():  # viser's notice covers part of the scene
        notice.locator("xpath=../..").get_by_role("button").first.click()
        time.sleep(3)


def app_picture(out: Path, logs: Path, scene: Path = DRESSER, name: str = "app.png") -> None:
    args = ["--scene", str(scene), "--samples", "4"]
    with start_app(args, logs, ROOT) as (url, _), chromium() as browser:
        page = open_page(browser, url, SCREENSHOT_VIEWPORT)
        run_once(page, 1)
        scrub_to(page, 8)  # a step with guidance at work: the gradient arrows show
        stitch(page)
        dismiss_notice(page)
        save_png(page.screenshot(), out / name)


def rerun_picture(out: Path, logs: Path, scene: Path = DRESSER, name: str = "rerun.png") -> None:
    rrd = logs / "run.rrd"
    record = [sys.executable, str(ROOT / "app.py"), "--scene", str(scene), "--record", str(rrd), "--headless"]
    result = subprocess.run([*record, "--samples", "8", "--steps", "16"], cwd=ROOT, capture_output=True, text=True)
    if not rrd.exists():
        raise RuntimeError(f"no recording (exit status {result.returncode}): {result.stderr[-2000:]}")
    viewer_picture(rrd, logs, out / name)


def viewer_picture(rrd: Path, logs: Path, png: Path) -> None:
    """``rrd`` in Rerun's web viewer, once its 3D view has settled, saved as ``png``."""
    with chromium(VIEWER_ARGS) as browser, web_viewer(rrd, logs / "rerun.log") as url:
        shot = settled_screenshot(browser, url)
    Image.fromarray(shot).save(png, optimize=True)
    print(f"wrote {png}")


def steps_pictures(out: Path, logs: Path) -> None:
    for planner, name, stitched in (("gpd", "app_gpd", False), ("gpd-7g", "app_gpd7g", True)):
        folder = logs / planner
        folder.mkdir()
        args = ["--scene", str(DRESSER), "--samples", "32", "--planner", planner]
        with start_app(args, folder, ROOT) as (url, _), chromium() as browser:
            page = open_page(browser, url, STEPS_VIEWPORT)
            run_once(page, 1)
            scrub_to(page, 8)
            page.wait_for_timeout(4000)  # the scene update drawn
            save_png(page.screenshot(), out / f"{name}_t8.png")
            if stitched:
                stitch(page)
                save_png(page.screenshot(), out / f"{name}_stitched.png")


def compare_picture(out: Path, logs: Path) -> None:
    """Guidance scale 1 (run 1) against 2 (run 2) on the dresser, compared at t = 8; the pair saved and opened
    in Rerun's web viewer."""
    recordings = logs / "recordings"
    args = ["--scene", str(DRESSER), "--samples", "8", "--recordings-dir", str(recordings)]
    with start_app(args, logs, ROOT) as (url, _), chromium() as browser:
        page = open_page(browser, url, STEPS_VIEWPORT)
        run_once(page, 1)
        scale = page.locator('[role=slider][aria-valuemax="3"]').first  # the guidance scale, in steps of 0.05
        scale.focus()
        for _ in range(20):
            scale.press("ArrowRight")
        run_once(page, 2)
        choose(page, "Compare with", "run 1: gpd, seed 0, 8 samples, scale 1, T 64")
        page.get_by_text("Run 2 against run 1").wait_for()
        scrub_to(page, 8)
        page.get_by_text("Run 2 against run 1").scroll_into_view_if_needed()
        dismiss_notice(page)
        page.wait_for_timeout(2000)
        save_png(page.screenshot(), out / "app_compare.png")
        page.get_by_role("button", name="Save recording").click()  # as dresser.rrd and dresser_vs_run1.rrd
        page.get_by_text("shows the two side by side").wait_for(timeout=STITCH_TIMEOUT_MS)
    viewer_picture(recordings / "dresser_vs_run1.rrd", logs, out / "rerun_pair.png")


def iiwa_pictures(out: Path, logs: Path) -> None:
    app_picture(out, logs, IIWA_DRESSER, "iiwa_app.png")
    rerun_picture(out, logs, IIWA_DRESSER, "iiwa_rerun.png")


PICTURES = {
    "app": app_picture,
    "rerun": rerun_picture,
    "steps": steps_pictures,
    "compare": compare_picture,
    "iiwa": iiwa_pictures,
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("pictures", nargs="*", metavar="PICTURE", help=f"any of {', '.join(PICTURES)} (default: all)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="folder to write to (default: %(default)s)")
    args = parser.parse_args()
    unknown = [name for name in args.pictures if name not in PICTURES]
    if unknown:
        parser.error(f"no picture named {', '.join(unknown)}; choose from {', '.join(PICTURES)}")
    args.out.mkdir(parents=True, exist_ok=True)
    for name in args.pictures or PICTURES:
        with tempfile.TemporaryDirectory() as logs:
            PICTURES[name](args.out, Path(logs))


if __name__ == "__main__":
    main()
