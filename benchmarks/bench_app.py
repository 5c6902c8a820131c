"""The app's speed figures: a live run as the browser sees it, scrub latency, a run's cost over the bare planner.

    python benchmarks/bench_app.py --stream --runs 3                           # Run -> steps on the page
    python benchmarks/bench_app.py --planner gpd-7g --samples 32 --repeats 1   # scrub latency for 7 x 32
    python benchmarks/bench_app.py --planner gpd --samples 32 --repeats 3      # app run vs bare planner
    python benchmarks/bench_app.py --page --planner gpd-7g --runs 5            # Run to "done" in the page vs bare

``--stream`` starts ``python app.py`` as a user does, opens it in headless Chromium, presses
Run and times, in the page, when each step's readout shows and when the websocket frames
arrive, against the server's own "done in X s"; it also gives each process's CPU share
(server, Chromium's renderer and GPU process) while idle and during the run. ``--variant
NAME=ROOT@WxH`` (repeatable) sets the checkout the app runs from and the tab's size; the
variants' runs alternate, so machine load hits them alike.

The app runs in this process (the same App as ``app.py``) with a headless Chromium
tab connected; the bare planner is ``diffusion_steps`` consumed with nothing drawn.
Runs alternate (bare, app, bare, app, ...) so machine load hits both alike; the first pair is
not counted, as it overlaps the page's loading (the browser and viser's sending of the scene
take both cores for several seconds after the tab connects). The scrub
latency is measured in the browser (:func:`gpd_viz.viz.browser.scrub_latencies`).
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import viser

from gpd_viz.costs import PRESETS
from gpd_viz.planners import PLANNERS, Context, Options, diffusion_steps
from gpd_viz.scene import load_scene
from gpd_viz.viz.app import App
from gpd_viz.viz.browser import (
    SCREENSHOT_VIEWPORT,
    chromium,
    free_port,
    open_page,
    run_once,
    scrub_latencies,
    start_app,
)
from gpd_viz.viz.scene_view import prepare

ROOT = Path(__file__).resolve().parents[1]
STREAM_PROBE = (Path(__file__).with_name("stream_probe.js")).read_text()
RUN_TIMEOUT = 300.0  # s


@dataclass
class Variant:
    """Where the app runs from and how big the tab is."""

    name: str
    root: Path
    viewport: dict

    @staticmethod
    def parse(text: str) -> Variant:
        """``NAME=ROOT@WxH``; ROOT and @WxH may be left out (this checkout, the README screenshot's tab)."""
        match = re.fullmatch(r"([\w.-]+)=([^@]*)(?:@(\d+)x(\d+))?", text)
        if match is None:
            raise argparse.ArgumentTypeError(f"variant {text!r}: expected NAME=ROOT@WxH")
        root = Path(match[2] or ROOT).resolve()
        if not (root / "app.py").exists():
            raise argparse.ArgumentTypeError(f"variant {text!r}: no app.py in {root}")
        viewport = {"width": int(match[3]), "height": int(match[4])} if match[3] else SCREENSHOT_VIEWPORT
        return Variant(match[1], root, viewport)


def cpu_seconds(pids: dict[str, list[int]]) -> dict[str, float]:
    """User + system CPU seconds so far per role (processes that ended meanwhile count 0)."""
    import psutil

    total = {}
    for role, ids in pids.items():
        total[role] = 0.0
        for pid in ids:
            try:
                times = psutil.Process(pid).cpu_times()
                total[role] += times.user + times.system
            except psutil.NoSuchProcess:
                pass
    return total


def roles(server_pid: int) -> dict[str, list[int]]:
    """This process's Chromium processes by role (browser, renderer, gpu-process, ...), and the app's server."""
    import psutil

    found: dict[str, list[int]] = {"server": [server_pid]}
    for child in psutil.Process().children(recursive=True):
        try:
            if "chrom" not in child.name():
                continue
            kind = next((a.split("=", 1)[1] for a in child.cmdline() if a.startswith("--type=")), "browser")
        except psutil.NoSuchProcess:
            continue
        found.setdefault(kind, []).append(child.pid)
    return found


def shares(before: dict[str, float], after: dict[str, float], seconds: float) -> dict[str, float]:
    """CPU % of one core per role over ``seconds``."""
    return {role: 100 * (after[role] - before.get(role, 0.0)) / seconds for role in after}


def app_env(root: Path, omp: int | None) -> dict[str, str]:
    """As a user starts the app from ``root``: torch picks its own thread count unless ``omp`` says otherwise."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    env["PYTHONPATH"] = str(root)
    if omp is not None:
        env["OMP_NUM_THREADS"] = str(omp)
    return env


def stream_once(variant: Variant, scene: Path, samples: int, logs: Path, idle_s: float, omp: int | None) -> dict:
    """One fresh app and browser: load, sit idle, press Run, wait for the last step; the page's timings."""
    args = ["--scene", str(scene), "--samples", str(samples)]
    with start_app(args, logs, variant.root, app_env(variant.root, omp)) as (url, server), chromium() as browser:
        return _measure(browser.new_page(viewport=variant.viewport), url, server.pid, idle_s)


def _quiet(page, quiet_s: float, timeout_s: float) -> None:
    """Wait until the page has drawn no frame for ``quiet_s`` (it has loaded and settled)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        last = page.evaluate("window.__probe.lastFrame")
        if page.evaluate("performance.timeOrigin + performance.now()") - last > quiet_s * 1000:
            return
        time.sleep(0.25)


def _measure(page, url: str, server_pid: int, idle_s: float) -> dict:
    page.add_init_script(STREAM_PROBE)
    page.set_default_timeout(RUN_TIMEOUT * 1000)
    loading = time.time()
    page.goto(url)
    page.get_by_role("button", name="Run").wait_for()
    _quiet(page, 2.0, 120.0)
    loaded_s = time.time() - loading
    pids = roles(server_pid)
    t0, cpu0 = time.monotonic(), cpu_seconds(pids)
    time.sleep(idle_s)
    t1, cpu1 = time.monotonic(), cpu_seconds(pids)
    page.evaluate("window.__probe.reset()")
    page.get_by_role("button", name="Run").click()
    page.get_by_text("done in").wait_for()
    page.get_by_text("Step t = 0 ").wait_for()
    _quiet(page, 2.0, RUN_TIMEOUT)
    probe = page.evaluate("window.__probe")
    t2, cpu2 = time.monotonic(), cpu_seconds(pids)
    start = probe["clicked"]
    after = lambda ms: (ms - start) / 1000  # noqa: E731 - s after Run was pressed
    batches = [(after(t), size) for t, size, _ in probe["batches"] if t >= start]
    big = [(t, size) for t, size in batches if size >= 1000]  # scene updates, not GUI ones
    steps = [(after(t), k) for t, k in probe["steps"]]
    slider = [(after(t), k) for t, k in probe["slider"] if t >= start]
    done_at = after(probe["done"])
    frames = [(after(t), ms) for t, ms in probe["frames"] if t >= start]
    return {
        "loaded_s": loaded_s,
        "server_done_s": probe["doneText"],
        "done_shown_s": done_at,
        "steps_shown": len({k for _, k in steps}),
        "steps_before_done": len({k for t, k in steps if t < done_at}),
        "slider_moves": len(slider),
        "first_step_s": steps[0][0] if steps else float("nan"),
        "last_step_s": steps[-1][0] if steps else float("nan"),
        "last_frame_s": big[-1][0] if big else float("nan"),
        "scene_updates": len(big),
        "run_bytes": sum(size for _, size in batches),
        "update_kb": statistics.median(size for _, size in big) / 1024 if big else float("nan"),
        "frames": len(frames),
        "frame_ms": statistics.median(ms for _, ms in frames) if frames else float("nan"),
        "idle_cpu": shares(cpu0, cpu1, t1 - t0),
        "run_cpu": shares(cpu1, cpu2, t2 - t1),
        "trace": steps,
        "slider_trace": slider,
        "batch_trace": big,
    }


def stream(args) -> None:
    variants = args.variant or [Variant("this", ROOT, SCREENSHOT_VIEWPORT)]
    results: dict[str, list[dict]] = {v.name: [] for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        for run in range(args.runs):
            for variant in variants:
                logs = Path(tmp) / f"{variant.name}_{run}"
                logs.mkdir()
                r = stream_once(variant, args.scene.resolve(), args.samples, logs, args.idle, args.omp)
                results[variant.name].append(r)
                cpu = lambda c: ", ".join(f"{k} {v:.0f}%" for k, v in sorted(c.items()) if v >= 1)  # noqa: E731
                print(
                    f"{variant.name} run {run + 1}: server done {r['server_done_s']:.1f} s; page: first step "
                    f"{r['first_step_s']:.1f} s, 'done' shown {r['done_shown_s']:.1f} s, last scene update "
                    f"{r['last_frame_s']:.1f} s, {r['steps_before_done']} steps shown before 'done' "
                    f"({r['steps_shown']} in all), slider moved {r['slider_moves']} times; "
                    f"{r['scene_updates']} scene updates of {r['update_kb']:.0f} kB "
                    f"median ({r['run_bytes'] / 1e6:.2f} MB); {r['frames']} long frames, {r['frame_ms']:.0f} ms "
                    f"median; CPU idle: {cpu(r['idle_cpu'])}; run: {cpu(r['run_cpu'])}",
                    flush=True,
                )
                if args.trace:
                    print("  readout (s after Run:t):", " ".join(f"{t:.1f}:{k}" for t, k in r["trace"]))
                    print("  slider (s after Run:t):", " ".join(f"{t:.1f}:{k}" for t, k in r["slider_trace"]))
                    print(
                        "  scene updates (s after Run:kB):",
                        " ".join(f"{t:.1f}:{b / 1024:.0f}" for t, b in r["batch_trace"]),
                    )
    print(f"\nmedians over {args.runs} runs, {args.planner} x {args.samples}, {args.scene.name}:")
    for name, runs in results.items():

        def med(key: str, runs=runs) -> float:
            return statistics.median(r[key] for r in runs)

        def cpu(phase: str, runs=runs) -> str:
            return ", ".join(
                f"{role} {statistics.median(r[phase].get(role, 0) for r in runs):.0f}%"
                for role in ("server", "renderer", "gpu-process", "browser")
            )

        print(
            f"  {name} ({next(v for v in variants if v.name == name).viewport}): "
            f"server done {med('server_done_s'):.1f} s, "
            f"first step shown {med('first_step_s'):.1f} s, last scene update {med('last_frame_s'):.1f} s, "
            f"'done' shown {med('done_shown_s'):.1f} s after Run; steps shown before 'done' "
            f"{med('steps_before_done'):.0f}; {med('update_kb'):.0f} kB per scene update, "
            f"{med('scene_updates'):.0f} updates; long frames {med('frame_ms'):.0f} ms; page load "
            f"{med('loaded_s'):.1f} s\n    CPU idle: {cpu('idle_cpu')}\n    CPU run:  {cpu('run_cpu')}"
        )


def page_runs(args) -> None:
    """``python app.py --planner P`` as a user starts it, Run pressed in Chromium until the page shows "done in",
    against the warm bare planner on one thread in this process; the two alternate, the first pair not counted."""
    import torch

    torch.set_num_threads(1)
    planner = PLANNERS[args.planner]
    options = Options(samples=args.samples)
    context = Context.build(load_scene(args.scene))
    bare_s, page_s, verdict_s = [], [], []
    app_args = ["--scene", str(args.scene), "--planner", args.planner, "--samples", str(args.samples)]
    with tempfile.TemporaryDirectory() as logs:
        with start_app(app_args, Path(logs), ROOT) as (url, _), chromium() as browser:
            page = open_page(browser, url, SCREENSHOT_VIEWPORT)
            for repeat in range(args.runs + 1):
                t0 = time.perf_counter()
                for _step in diffusion_steps(planner, context, options, PRESETS[planner.preset]):
                    pass
                bare_s.append(time.perf_counter() - t0)
                page_s.append(run_once(page, repeat + 1))
                verdict_s.append(page_s[-1] + verdict_wait(page, repeat + 1))
                said = page.get_by_text("done in").first.inner_text().split("done in")[1].split()[0]
                print(
                    f"{'warm-up: ' if repeat == 0 else ''}bare {bare_s[-1]:.2f} s, page {page_s[-1]:.2f} s "
                    f"(the server says done in {said} s), pybullet's verdict shown {verdict_s[-1]:.2f} s",
                    flush=True,
                )
    bare, shown = statistics.median(bare_s[1:]), statistics.median(page_s[1:])
    print(
        f"{args.planner} x {args.samples} on {args.scene.name}: Run pressed to 'done in' shown, median {shown:.2f} s; "
        f"bare planner (one thread) median {bare:.2f} s; ratio {shown / bare:.2f} ({args.runs} runs each); "
        f"pybullet's verdict shown, median {statistics.median(verdict_s[1:]):.2f} s"
    )


def verdict_wait(page, number: int) -> float:
    """Seconds from now until run ``number``'s message gives pybullet's verdict (it follows "done")."""
    t0, message = time.perf_counter(), page.get_by_text(f"(run {number}) done in").first
    while "pass pybullet" not in message.inner_text():
        if time.perf_counter() - t0 > RUN_TIMEOUT:
            raise TimeoutError(f"run {number}: no verdict within {RUN_TIMEOUT:.0f} s")
        time.sleep(0.02)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", type=Path, default=ROOT / "scenes" / "dresser.json")
    parser.add_argument("--planner", default="gpd")
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--stream", action="store_true", help="time a run as the browser sees it")
    parser.add_argument(
        "--page", action="store_true", help="Run pressed to 'done in' shown, against the bare planner (--runs each)"
    )
    parser.add_argument("--runs", type=int, default=3, help="--stream: runs per variant")
    parser.add_argument(
        "--variant",
        type=Variant.parse,
        action="append",
        help=f"--stream: NAME=ROOT@WxH, repeatable (default: this checkout, {SCREENSHOT_VIEWPORT})",
    )
    parser.add_argument("--idle", type=float, default=5.0, help="--stream: s of idle CPU measured before Run")
    parser.add_argument(
        "--omp",
        type=int,
        default=None,
        help="--stream: OMP_NUM_THREADS for the app (default: unset, as a user runs it)",
    )
    parser.add_argument("--trace", action="store_true", help="--stream: print when each step showed")
    args = parser.parse_args()
    if args.page:
        page_runs(args)
        return
    if args.stream:
        stream(args)
        return
    options = Options(samples=args.samples)
    scene_path = args.scene
    prepared = prepare(load_scene(scene_path))
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
    app = App(server, {scene_path.name: scene_path}, scene_path.name, prepared, options, 64, args.planner)
    panel = app.run_panel
    context = Context.build(prepared.scene)
    bare_s, app_s = [], []
    with chromium() as browser:
        page = open_page(browser, f"http://127.0.0.1:{port}", {"width": 400, "height": 300})
        for repeat in range(args.repeats + 1):  # the first pair only warms up: the page is still loading
            t0 = time.perf_counter()
            for _step in diffusion_steps(
                PLANNERS[args.planner], context, options, PRESETS[PLANNERS[args.planner].preset]
            ):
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
        latencies = scrub_latencies(page, presses=40)
    server.stop()
    ratio = statistics.median(app_s) / statistics.median(bare_s)
    print(
        f"{args.planner} x {args.samples}: bare median {statistics.median(bare_s):.2f} s, app median "
        f"{statistics.median(app_s):.2f} s, ratio {ratio:.2f}; scrub latency median "
        f"{statistics.median(latencies):.1f} ms, p95 {statistics.quantiles(latencies, n=20)[-1]:.1f} ms, "
        f"max {max(latencies):.1f} ms ({len(latencies)} scrubs)"
    )


if __name__ == "__main__":
    main()
