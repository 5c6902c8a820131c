"""``python -m gpd_viz <command>`` (also installed as ``gpd-viz``).

Exit codes: 0 success, 1 the command ran and found a problem (e.g. invalid
problems), 2 bad input (unreadable file, bad option).
"""

from __future__ import annotations

import argparse
import sys
from collections import defaultdict


def _check(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .collision import ExactChecker
    from .importers import load_problems
    from .validity import check_problem

    errors: list = []
    problems = [p for path in args.paths for p in load_problems(path, errors)]
    for e in errors:
        print(f"error: {e}")
    counts: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    invalid: list[str] = []
    for problem in tqdm(problems, desc="checking", unit="problem", disable=args.quiet or None, file=sys.stderr):
        with ExactChecker(problem.scene) as checker:
            report = check_problem(problem.scene, checker)
        counts[problem.set][1] += 1
        if report.valid:
            counts[problem.set][0] += 1
        else:
            invalid.extend(f"invalid {problem.set}/{problem.name} ({problem.scene.source}): {m}"
                           for m in report.messages())
    for line in invalid:
        print(line)
    for name, (good, total) in counts.items():
        print(f"{name}: {good}/{total} valid")
    good = sum(c[0] for c in counts.values())
    total = sum(c[1] for c in counts.values()) + len(errors)
    print(f"valid: {good}/{total}")
    return 0 if good == total else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gpd-viz", description="Guided Polynomial Diffusion motion planning")
    commands = parser.add_subparsers(dest="command", required=True, metavar="command")
    check = commands.add_parser(
        "check", help="validate scene files or benchmark folders and judge their start and goal",
        description="Load scene .json files, MoveIt (MotionBenchMaker) folders or robometrics .yaml files, "
                    "validate them, and count the problems whose start and goal are valid under the exact "
                    "pybullet checker. The last line is 'valid: N/M'.")
    check.add_argument("paths", nargs="+", metavar="PATH", help="scene file, problem file or folder")
    check.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    check.set_defaults(run=_check)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .scene import SceneError

    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
