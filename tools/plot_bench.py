"""Success against planning-time budget, one curve per planner (an anytime view of bench records).

A problem counts as solved within budget b when the planner succeeded and its total time
was at most b; invalid problems are left out. The records' times are on the clock the bench ran
with (``bench --clock``: wall-clock, or the planner's CPU seconds) on the machine that ran it.

    python tools/plot_bench.py docs/bench/heldout_mbm_2026-12-14.json --out docs/success_vs_time.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gpd_viz.bench import Record, read_run, success_by_budget  # noqa: E402
from gpd_viz.planners import PLANNERS  # noqa: E402


def pyplot():
    """matplotlib's pyplot without a display, or a clear error when matplotlib is missing."""
    try:
        import matplotlib
    except ImportError:
        raise SystemExit("error: plots need matplotlib; pip install 'gpd_viz[plots]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_anytime(records: list[Record], out: Path, title: str, clock: str = "wall") -> None:
    times = [r.time_total_s for r in records if r.success and r.time_total_s > 0]
    if not times:
        raise SystemExit("error: no successful record to plot")
    budgets = np.geomspace(min(0.01, min(times)), max(times) * 1.05, 400)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    shares = success_by_budget(records, budgets)
    order = {name: i for i, name in enumerate(PLANNERS)}
    # one colour per planner in every plot, whatever order the records come in
    for planner in sorted(shares, key=lambda p: order.get(p, len(order))):
        colour = f"C{order[planner] % 10}" if planner in order else None
        ax.step(budgets, 100 * shares[planner], where="post", label=planner, color=colour)
    problems = len({(r.set, r.problem) for r in records if not r.invalid})
    ax.set(
        xscale="log",
        xlabel="planning-time budget (s, " + ("wall clock" if clock == "wall" else "CPU") + ")",
        ylabel="solved within budget (%)",
        ylim=(0, 101),
        title=f"{title} ({problems} problems)",
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("records", nargs="+", help="bench --json files")
    parser.add_argument("--out", default="docs/success_vs_time.png")
    parser.add_argument("--title", default="success against planning-time budget")
    args = parser.parse_args()
    runs = [read_run(path) for path in args.records]
    clocks = {(options or {}).get("clock", "wall") for _, options in runs}
    if len(clocks) > 1:
        raise SystemExit("error: the files ran on different clocks (bench --clock); plot them apart")
    plot_anytime([r for records, _ in runs for r in records], Path(args.out), args.title, clocks.pop())


if __name__ == "__main__":
    main()
