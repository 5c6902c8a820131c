"""gpd and gpds success against diffusion steps T (the schedule respaced) or samples per guide.

One resumable ``bench --json`` file per value under --out (re-running the same command
continues), then a plot of success with Wilson 95% intervals against the value.

    python tools/sweep.py --param steps --values 8,16,32,64 --problems scenes/heldout \
        ../shared/benchmarks/motionbenchmaker --out docs/bench/sweep_steps --png docs/success_vs_steps.png
    python tools/sweep.py --param samples --values 8,16,32,64 --problems scenes/heldout \
        ../shared/benchmarks/motionbenchmaker --out docs/bench/sweep_samples --png docs/success_vs_samples.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from plot_bench import pyplot  # noqa: E402

from gpd_viz import cli  # noqa: E402
from gpd_viz.bench import read_records, wilson  # noqa: E402
from gpd_viz.clock import Clock  # noqa: E402

LABELS = {"steps": "diffusion steps T (respaced)", "samples": "samples per guide"}


def plot_sweep(param: str, values: list[int], files: list[Path], out: Path, title: str) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    records = {v: [r for r in read_records(f) if not r.invalid] for v, f in zip(values, files)}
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
        ax.errorbar(xs, ys, yerr=[lo, hi], marker="o", capsize=3, label=planner)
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
    print(f"wrote {out}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--param", choices=sorted(LABELS), required=True)
    parser.add_argument("--values", default="8,16,32,64")
    parser.add_argument("--planners", default="gpd,gpds")
    parser.add_argument("--problems", nargs="+", required=True, metavar="PATH")
    parser.add_argument("--limit", type=int, default=None, help="at most N problems per problem set")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--clock", choices=[str(c) for c in Clock], default="wall", help="bench --clock")
    parser.add_argument("--out", required=True, help="folder for one bench --json file per value")
    parser.add_argument("--png", required=True)
    parser.add_argument("--title", default=None)
    parser.add_argument("--plot-only", action="store_true", help="plot the files already there")
    args = parser.parse_args()
    values = [int(v) for v in args.values.split(",")]
    files = [Path(args.out) / f"{args.param}_{v}.json" for v in values]
    if not args.plot_only:
        for v, f in zip(values, files):
            flag = "--steps" if args.param == "steps" else "--samples"
            common = [
                "bench",
                "--problems",
                *args.problems,
                "--planners",
                args.planners,
                "--workers",
                str(args.workers),
                "--clock",
                args.clock,
                "--json",
                str(f),
                flag,
                str(v),
                "-q",
            ]
            code = cli.main(common + (["--limit", str(args.limit)] if args.limit else []))
            if code != 0:
                return code
    missing = [str(f) for f in files if not f.exists()]
    if missing:
        print(f"error: no records at {', '.join(missing)}", file=sys.stderr)
        return 2
    plot_sweep(args.param, values, files, Path(args.png), args.title or f"gpd and gpds against {LABELS[args.param]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
