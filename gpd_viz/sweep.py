"""``gpd-viz sweep``: gpd and gpds success against diffusion steps T (the schedule respaced) or samples per
guide.

One resumable ``bench --json`` file per value under --out (re-running the same command
continues), then a plot of success with Wilson 95% intervals against the value.

    gpd-viz sweep --param steps --values 8,16,32,64 --problems scenes/heldout \\
        ../shared/benchmarks/motionbenchmaker --out docs/bench/sweep_steps --png docs/success_vs_steps.png
    gpd-viz sweep --param samples --values 8,16,32,64 --problems scenes/heldout \\
        ../shared/benchmarks/motionbenchmaker --out docs/bench/sweep_samples --png docs/success_vs_samples.png
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from .clock import Clock
from .exit_codes import EXIT_OK, EXIT_USAGE

LABELS = {"steps": "diffusion steps T (respaced)", "samples": "samples per guide"}


def positive_values(text: str) -> list[int]:
    """``--values 8,16,32``: positive integers, at least one."""
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected comma-separated integers, e.g. 8,16,32,64") from None
    if not values or min(values) <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: every value must be positive")
    return values


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--param", choices=sorted(LABELS), required=True, help="what the values set")
    parser.add_argument("--values", type=positive_values, default=[8, 16, 32, 64], help="comma-separated")
    parser.add_argument("--planners", default="gpd,gpds", help="bench --planners")
    parser.add_argument("--problems", nargs="+", required=True, metavar="PATH", help="bench --problems")
    parser.add_argument("--limit", type=int, default=None, help="at most N problems per problem set")
    parser.add_argument("--workers", type=int, default=1, help="bench --workers")
    parser.add_argument("--clock", choices=[str(c) for c in Clock], default=str(Clock.WALL), help="bench --clock")
    parser.add_argument("--out", type=Path, required=True, help="folder for one bench --json file per value")
    parser.add_argument("--png", type=Path, required=True, help="the plot to write")
    parser.add_argument("--title", default=None)
    parser.add_argument("--plot-only", action="store_true", help="plot the files already there")


def sweep_files(out: Path, param: str, values: list[int]) -> list[Path]:
    return [out / f"{param}_{v}.json" for v in values]


def bench_command(args: argparse.Namespace, value: int, out: Path) -> list[str]:
    """``gpd-viz bench`` for one value, as its own process: each value's run is the bench a user would run."""
    return [
        sys.executable,
        "-m",
        "gpd_viz",
        "bench",
        "--problems",
        *map(str, args.problems),
        "--planners",
        args.planners,
        "--workers",
        str(args.workers),
        "--clock",
        args.clock,
        "--json",
        str(out),
        f"--{args.param}",
        str(value),
        "-q",
        *(["--limit", str(args.limit)] if args.limit is not None else []),  # bench refuses a bad one
    ]


def plot_sweep(param: str, values: list[int], runs: list[list], out: Path, title: str) -> None:
    """Success with its Wilson interval per planner against the values; ``runs``: each value's records."""
    from .bench import wilson
    from .plots import planner_colour, pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    records = {v: [r for r in rs if not r.invalid] for v, rs in zip(values, runs)}
    planners = list(dict.fromkeys(r.planner for rs in records.values() for r in rs))
    problems = len({(r.set, r.problem) for rs in records.values() for r in rs})
    for k, planner in enumerate(planners):
        xs, ys, lo, hi = [], [], [], []
        for v in values:
            rs = [r for r in records[v] if r.planner == planner]
            if rs:
                good = sum(r.success for r in rs)
                low, high = wilson(good, len(rs))
                xs.append(v * (1 + 0.04 * (k - (len(planners) - 1) / 2)))  # side by side, not on top
                ys.append(100 * good / len(rs))
                lo.append(ys[-1] - 100 * low)
                hi.append(100 * high - ys[-1])
        ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=planner, color=planner_colour(planner))
    ax.set(
        xscale="log",
        xlabel=LABELS[param],
        ylabel="success (%), Wilson 95% interval",
        ylim=(0, 105),
        title=f"{title} ({problems} problems)",
    )
    ax.set_xticks(values, [str(v) for v in values])
    ax.minorticks_off()
    ax.grid(True, alpha=0.3)
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    from .bench import read_records
    from .plots import png_path

    try:
        png = png_path(args.png, "--png")  # before the benches, not after
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    files = sweep_files(args.out, args.param, args.values)
    if not args.plot_only:
        for value, out in zip(args.values, files):
            code = subprocess.call(bench_command(args, value, out))
            if code != EXIT_OK:
                return code
    missing = [str(f) for f in files if not f.exists()]
    if missing:
        print(f"error: no records at {', '.join(missing)}", file=sys.stderr)
        return EXIT_USAGE
    try:
        runs = [read_records(file) for file in files]
        plot_sweep(args.param, args.values, runs, png, args.title or f"gpd and gpds against {LABELS[args.param]}")
    except (OSError, ValueError, ImportError) as e:  # a file's error names it
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(f"wrote {png}")
    return EXIT_OK
