"""The benchmark: every planner on every problem, judged alike, summarised per problem set.

One :class:`Record` per (planner, problem). An invalid problem (start or goal) is
recorded as a failure for every planner; an exception inside a planner is
recorded for that planner and problem, and the run goes on.
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from .evaluation import jerk, judge, path_length
from .importers import Problem
from .planners import Context, Options, Planner, ProblemError


@dataclass(frozen=True)
class Record:
    planner: str
    set: str
    problem: str
    success: bool
    time_denoise_s: float
    time_stitch_s: float
    time_total_s: float
    path_length: float | None
    jerk: float | None
    failure: str | None

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def run_problem(problem: Problem, planners: list[Planner], options: Options) -> Iterator[Record]:
    """The records of all planners on one problem."""
    def failed(name: str, failure: str, total: float = 0.0) -> Record:
        return Record(name, problem.set, problem.name, False, 0.0, 0.0, total, None, None, failure)

    try:
        context = Context.build(problem.scene, options.device, options.seed)
    except ProblemError as e:
        yield from (failed(p.name, f"invalid problem: {e}") for p in planners)
        return
    with context:
        for planner in planners:
            try:
                plan = planner.run(context, options)
            except Exception as e:  # one planner's crash must not end the run
                yield failed(planner.name, f"error: {type(e).__name__}: {e}")
                continue
            failure = plan.failure or judge(context, plan.path)
            ok = failure is None
            yield Record(planner.name, problem.set, problem.name, ok, plan.time_denoise_s, plan.time_stitch_s,
                         plan.time_total_s, path_length(plan.path) if ok else None, jerk(plan.path) if ok else None,
                         failure)


def run(problems: list[Problem], planners: list[Planner], options: Options) -> Iterator[Record]:
    """Every planner on every problem; problem k gets seed ``options.seed + k``."""
    for k, problem in enumerate(problems):
        yield from run_problem(problem, planners, dataclasses.replace(options, seed=options.seed + k))


def _stat(values: list[float], q: float) -> str:
    return f"{np.percentile(values, q):.3f}" if values else "-"


COLUMNS = ("planner", "n", "success %", "denoise med", "denoise p90", "stitch med", "stitch p90", "total med",
           "total p90", "length med", "jerk med")


def summary_rows(records: list[Record]) -> dict[str, list[tuple[str, ...]]]:
    """Per problem set, one row per planner (in first-seen order) with the :data:`COLUMNS`.

    Times are over all problems the planner ran on (a failure's time counts);
    path length and jerk over its successes. Invalid problems are left out.
    """
    by_set: dict[str, dict[str, list[Record]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        if not (r.failure or "").startswith("invalid problem"):
            by_set[r.set][r.planner].append(r)
    tables = {}
    for name, by_planner in by_set.items():
        rows = []
        for planner, rs in by_planner.items():
            good = [r for r in rs if r.success]
            times = {k: [getattr(r, f"time_{k}_s") for r in rs] for k in ("denoise", "stitch", "total")}
            rows.append((planner, str(len(rs)), f"{100 * len(good) / len(rs):.1f}",
                         _stat(times["denoise"], 50), _stat(times["denoise"], 90),
                         _stat(times["stitch"], 50), _stat(times["stitch"], 90),
                         _stat(times["total"], 50), _stat(times["total"], 90),
                         _stat([r.path_length for r in good], 50),
                         f"{np.median([r.jerk for r in good]):.0f}" if good else "-"))
        tables[name] = rows
    return tables


def format_tables(records: list[Record]) -> str:
    """Markdown tables, one per problem set (times in seconds, length in rad, jerk in rad/s^3)."""
    out = []
    invalid = sorted({(r.set, r.problem) for r in records if (r.failure or "").startswith("invalid problem")})
    tables = summary_rows(records)
    for name in dict.fromkeys(r.set for r in records):
        out.append(f"### {name}\n")
        if name in tables:
            out.append("| " + " | ".join(COLUMNS) + " |")
            out.append("|" + "---|" * len(COLUMNS))
            out.extend("| " + " | ".join(row) + " |" for row in tables[name])
        skipped = [p for s, p in invalid if s == name]
        if skipped:
            out.append(f"\n{len(skipped)} invalid problem(s) left out: {', '.join(skipped)}")
        out.append("")
    return "\n".join(out)


def paper_tables(records: list[Record]) -> str:
    """The paper's two tables from benchmark records, as markdown.

    Table I: success % of each planner (rows) on each problem set (columns).
    Table II: over all sets, median time of denoising, stitching and in total (s), and the
    median path length (rad) and jerk (rad/s^3) of the successful paths.
    """
    valid = [r for r in records if not (r.failure or "").startswith("invalid problem")]
    sets = list(dict.fromkeys(r.set for r in valid))
    planners = list(dict.fromkeys(r.planner for r in valid))
    cell: dict[tuple[str, str], list[Record]] = defaultdict(list)
    for r in valid:
        cell[(r.planner, r.set)].append(r)
    count = {s: len({r.problem for r in valid if r.set == s}) for s in sets}
    lines = ["| planner | " + " | ".join(f"{s} (n={count[s]})" for s in sets) + " | all |",
             "|---|" + "---|" * (len(sets) + 1)]
    for p in planners:
        rs = [r for s in sets for r in cell[(p, s)]]
        shares = [f"{100 * np.mean([r.success for r in cell[(p, s)]]):.0f}" if cell[(p, s)] else "-" for s in sets]
        lines.append(f"| {p} | " + " | ".join(shares) +
                     f" | {100 * np.mean([r.success for r in rs]):.1f} |")
    lines += ["", "| planner | denoise med (s) | stitch med (s) | total med (s) | total p90 (s) | length med (rad) "
              "| jerk med (rad/s^3) |", "|---|---|---|---|---|---|---|"]
    for p in planners:
        rs = [r for r in valid if r.planner == p]
        good = [r for r in rs if r.success]
        lines.append(f"| {p} | {_stat([r.time_denoise_s for r in rs], 50)} | {_stat([r.time_stitch_s for r in rs], 50)} "
                     f"| {_stat([r.time_total_s for r in rs], 50)} | {_stat([r.time_total_s for r in rs], 90)} "
                     f"| {_stat([r.path_length for r in good], 50)} | "
                     + (f"{np.median([r.jerk for r in good]):.0f} |" if good else "- |"))
    return "\n".join(lines)


def read_records(path) -> list[Record]:
    """Records from a ``bench --json`` file."""
    import json
    from pathlib import Path

    return [Record(**r) for r in json.loads(Path(path).read_text())["records"]]
