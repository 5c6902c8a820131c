"""``gpd-viz plot``: success against planning-time budget, one curve per planner (an anytime view of bench
records).

A problem counts as solved within budget b when the planner succeeded and its total time
was at most b; invalid problems are left out. The records' times are on the clock the bench ran
with (``bench --clock``: wall-clock, or the planner's CPU seconds) on the machine that ran it.

    gpd-viz plot docs/bench/heldout_mbm_2026-12-14.json --out docs/success_vs_time.png
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from .exit_codes import EXIT_OK, EXIT_USAGE
from .writable import check_writable

if TYPE_CHECKING:  # the bench and planners import torch: the command line imports this module at start
    from .bench import Record


def pyplot():
    """matplotlib's pyplot drawing to files, not a display; ImportError saying how to install it."""
    try:
        import matplotlib
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'gpd_viz[plots]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png_path(out: Path, flag: str) -> Path:
    """The file a plot for ``out`` goes to: ``out``, with ``.png`` added to a name without a suffix as matplotlib
    would add it; ValueError for a folder."""
    check_writable(out, flag, example="plot.png")
    return out if out.suffix else out.with_suffix(".png")


def planner_colour(planner: str) -> str | None:
    """One colour per planner in every plot, whatever order the records come in."""
    from .planners import PLANNERS

    order = list(PLANNERS)
    return f"C{order.index(planner) % 10}" if planner in order else None


def plot_anytime(records: list[Record], out: Path, title: str, clock: str = "wall") -> None:
    """Write the share of problems each planner solved within each budget; ValueError when nothing succeeded."""
    import numpy as np

    from .bench import success_by_budget
    from .planners import PLANNERS

    times = [r.time_total_s for r in records if r.success and r.time_total_s > 0]
    if not times:
        raise ValueError("no successful record to plot")
    budgets = np.geomspace(min(0.01, min(times)), max(times) * 1.05, 400)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    shares = success_by_budget(records, budgets)
    order = {name: i for i, name in enumerate(PLANNERS)}
    for planner in sorted(shares, key=lambda p: order.get(p, len(order))):
        ax.step(budgets, 100 * shares[planner], where="post", label=planner, color=planner_colour(planner))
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
    plt.close(fig)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("records", nargs="+", metavar="RECORDS.json", help="bench --json files")
    parser.add_argument("--out", type=Path, default=Path("docs/success_vs_time.png"), help="PNG to write")
    parser.add_argument("--title", default="success against planning-time budget")


def run(args: argparse.Namespace) -> int:
    from .bench import read_run

    try:
        out = png_path(args.out, "--out")
        runs = [read_run(path) for path in args.records]
        clocks = {(options or {}).get("clock", "wall") for _, options in runs}
        if len(clocks) > 1:
            raise ValueError("the files ran on different clocks (bench --clock); plot them apart")
        plot_anytime([r for records, _ in runs for r in records], out, args.title, clocks.pop())
    except (OSError, ValueError, ImportError) as e:  # a file's error names it
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    print(f"wrote {out}")
    return EXIT_OK
