"""The paper's Table I (success per problem set) and Table II (time, length, jerk) from bench records,
then its claims C1-C4, each checked planner against planner on the same problems (gpd_viz.claims).

Every success rate comes with its Wilson 95% interval, ``rate [low-high]`` in %; a set with no
valid problem is named below Table I instead of rated.

    python -m gpd_viz bench --problems scenes/heldout ../shared/benchmarks/motionbenchmaker \
        --planners pd,gpd,gpd-7g,gpds,pds,gs,waypoint,rrt-connect --limit 10 --json bench.json
    python tools/paper_tables.py bench.json [more.json ...]

A planner run twice with different models goes in under another name, e.g. the waypoint baseline with a
model trained on a 256-step schedule (the claims compare it as ``waypoint-256``):

    python tools/paper_tables.py hard.json waypoint256_hard.json --rename waypoint256_hard.json waypoint=waypoint-256
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from gpd_viz.bench import combine_runs, paper_tables  # noqa: E402
from gpd_viz.claims import claims_table  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("records", nargs="+", help="bench --json files")
    parser.add_argument(
        "--rename",
        nargs=2,
        action="append",
        default=[],
        metavar=("FILE", "OLD=NEW"),
        help="call planner OLD of FILE (one of the records) NEW",
    )
    args = parser.parse_args()
    renames: dict[str, dict[str, str]] = {}
    for path, pair in args.rename:
        old, sep, new = pair.partition("=")
        if not (sep and old and new):
            parser.error(f"--rename {path} {pair}: expected OLD=NEW, e.g. waypoint=waypoint-256")
        renames.setdefault(path, {})[old] = new
    try:
        records = combine_runs(args.records, renames)
    except (OSError, ValueError) as e:
        parser.error(str(e))
    print(paper_tables(records))
    print("\n**The paper's claims**, paired on the problems both planners ran (McNemar for success, the median")
    print("per-problem time ratio with its 95% interval for speed)\n")
    print(claims_table(records))


if __name__ == "__main__":
    main()
