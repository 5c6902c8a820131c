"""A benchmark's failures, read from ``bench --json`` records, for the app to step through.

Each failed record carries the app command that replays it (``bench.replay_command``): the problem's
file and key, the app's planner, the seed, the samples and T. :func:`read_failures` turns the records
into :class:`Failure` entries, one per failure, and says in one line each what it could not use:
records whose problem file is missing here (records from another checkout), records written without a
replay command, invalid problems.
"""

from __future__ import annotations

import argparse
import json
import shlex
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from ..planners import LEVERS_UNNAMED, SAMPLER_FLAGS

# Why a plan failed, from the failure text the benchmark wrote (evaluation.judge, stitching, OMPL).
REASONS = ("collides", "limits", "goal not reached", "no stitch", "no path", "other")
_REASON_MARKS = (
    ("collides", ("collides with", "self-collision")),
    ("limits", ("joint limit",)),
    ("goal not reached", ("misses the goal", "does not begin at the start")),
    ("no stitch", ("no stitch", "stitching took")),
    ("no path", ("no path",)),
)


def reason_of(text: str) -> str:
    """The reason class (one of REASONS) of a failure text."""
    for reason, marks in _REASON_MARKS:
        if any(mark in text for mark in marks):
            return reason
    return "other"


@dataclass(frozen=True, kw_only=True)
class Failure:
    """One failed record and what the app needs to open it as the benchmark ran it."""

    set: str
    problem: str
    planner: str  # as benchmarked: gpds, rrt-connect, ...
    seed: int
    text: str  # the benchmark's failure text
    scene: Path  # the problem's file
    key: str | None  # which problem of the file (--problem), for a set
    app_planner: str | None  # the app's planner for it (gpds -> gpd); None for gs and rrt-connect
    samples: int
    steps: int | None
    late_updates: int
    refine_steps: int

    @property
    def reason(self) -> str:
        return reason_of(self.text)

    @property
    def label(self) -> str:
        return f"{self.set}/{self.problem} {self.planner} seed {self.seed}"


@dataclass(frozen=True)
class Failures:
    entries: list[Failure]
    records: int  # records in the file
    notes: list[str] = field(default_factory=list)  # one line per kind of record that was left out

    def filtered(self, planner: str | None = None, set: str | None = None, reason: str | None = None) -> list[Failure]:
        """The entries of that planner, set and reason (None: any)."""
        return [
            f
            for f in self.entries
            if (planner is None or f.planner == planner)
            and (set is None or f.set == set)
            and (reason is None or f.reason == reason)
        ]


def _replay_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    parser.add_argument("--scene", type=Path, default=None)
    parser.add_argument("--problem", default=None)
    parser.add_argument("--planner", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--samples", type=int, default=32)
    parser.add_argument("--steps", type=int, default=None)
    for flag, name, _, _ in SAMPLER_FLAGS:
        parser.add_argument(flag, dest=name, type=int, default=LEVERS_UNNAMED[name])
    return parser


def _failure(record: dict, root: Path) -> Failure | str:
    """The record's entry, or why it cannot be one (a short phrase that notes group by)."""
    replay = record.get("replay")
    if not isinstance(replay, str):
        return "written without a replay command (an older benchmark)"
    try:
        args, _ = _replay_parser().parse_known_args(shlex.split(replay))  # "python -m gpd_viz app" are extras
    except (ValueError, argparse.ArgumentError):
        args = None
    if args is None or args.scene is None:
        return "with a replay command this app cannot read"
    scene = args.scene if args.scene.is_absolute() or args.scene.exists() else root / args.scene
    if not scene.exists():
        return f"whose problem file is missing here (e.g. {args.scene}; records from another checkout?)"
    return Failure(
        set=str(record.get("set", "")),
        problem=str(record.get("problem", "")),
        planner=str(record.get("planner", "")),
        seed=args.seed if record.get("seed") is None else int(record["seed"]),
        text=str(record.get("failure") or "failed"),
        scene=scene,
        key=args.problem,
        app_planner=args.planner,
        samples=args.samples,
        steps=args.steps,
        late_updates=args.late_updates,
        refine_steps=args.refine_steps,
    )


def read_failures(path: Path, root: Path) -> Failures:
    """The failures of a ``bench --json`` file; problem paths are relative to the working folder or ``root``.

    Raises ValueError, naming the file, for a file that is not a benchmark's records."""
    try:
        data = json.loads(Path(path).read_text())
    except OSError as e:
        raise ValueError(f"--records {path}: cannot read it ({e.strerror or e})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"--records {path}: not JSON ({e})") from None
    records = data.get("records") if isinstance(data, dict) else None
    if not isinstance(records, list) or not all(isinstance(r, dict) and "success" in r for r in records):
        raise ValueError(f"--records {path}: expected bench --json output, an object whose 'records' is a list")
    entries: list[Failure] = []
    left_out: Counter = Counter()
    for record in records:
        if record["success"]:
            continue
        if str(record.get("failure") or "").startswith("invalid problem"):
            left_out["of invalid problems (nothing to plan)"] += 1
            continue
        found = _failure(record, root)
        if isinstance(found, Failure):
            entries.append(found)
        else:
            left_out[found] += 1
    notes = [f"{n} failure(s) left out: {why}" for why, n in left_out.items()]
    return Failures(entries, len(records), notes)
