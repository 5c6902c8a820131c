"""The benchmark: every planner on every problem, judged alike, summarised per problem set.

One :class:`Record` per (planner, problem, seed). An invalid problem (start or goal) is
recorded as a failure for every planner; an exception inside a planner is recorded for
that planner and problem, and the run goes on. :func:`run_tasks` runs problems in this
process, in worker processes (one thread each; a worker that dies, or hangs for longer than
the plan timeout, is recorded as a failure of the planners it had not finished, and replaced)
or on a Ray cluster. Success rates come with Wilson 95% intervals (:func:`wilson`). A failure's
record carries the app command that replays it (:func:`replay_command`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import shlex
import time
import typing
from collections import defaultdict
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .diffusion.denoiser import Space
from .evaluation import jerk, judge, path_length
from .importers import Problem
from .planners import (
    APP_PLANNER_OF,
    APP_PLANNERS,
    DEFAULT_CHECKPOINTS,
    LEVERS_UNNAMED,
    SAMPLER_FLAGS,
    Context,
    Options,
    Planner,
    ProblemError,
    get_planner,
)
from .ray_cluster import init_ray
from .writable import check_writable

Z95 = 1.959963984540054  # the standard normal's 97.5% quantile


@dataclass(frozen=True, kw_only=True)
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
    seed: int | None  # the problem's planning seed; None where it is not known
    replay: str | None  # a failure's app command (replay_command); None for a success, or where it is not known

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @property
    def key(self) -> tuple:
        """What a resumed run matches on: (set, problem, planner, seed)."""
        return (self.set, self.problem, self.planner, self.seed)

    @property
    def invalid(self) -> bool:
        return (self.failure or "").startswith("invalid problem")


def replay_command(problem: Problem, planner: str, seed: int, options: Options) -> str | None:
    """``python -m gpd_viz app ...``: the app on ``problem`` with the planner, seed, samples, steps and checkpoints
    of the benchmark's run (add ``--headless --record OUT.rrd`` to plan once without a browser). For a
    planner the app does not run (gs, rrt-connect) the command opens the problem with the seed. None for
    a problem not read from a file."""
    if problem.scene.source is None:
        return None
    args = ["python", "-m", "gpd_viz", "app", "--scene", problem.scene.source]
    if problem.key is not None:
        args += ["--problem", problem.key]
    app_planner = APP_PLANNER_OF.get(planner, planner)
    if app_planner in APP_PLANNERS:
        args += ["--planner", app_planner]
    args += ["--seed", str(seed), "--samples", str(options.samples)]
    if options.steps is not None:
        args += ["--steps", str(options.steps)]
    for flag, name, _, _ in SAMPLER_FLAGS:  # always named: the record replays as it ran whatever the defaults
        args += [flag, str(getattr(options, name))]
    for flag, space in (("--checkpoint", Space.POLYNOMIAL), ("--waypoint-checkpoint", Space.WAYPOINT)):
        given = (options.checkpoints or {}).get(space, DEFAULT_CHECKPOINTS[space])
        if given != DEFAULT_CHECKPOINTS[space]:
            args += [flag, str(given)]
    return shlex.join(args)


def _failed(problem: Problem, planner: str, seed: int, failure: str, options: Options) -> Record:
    return Record(
        planner=planner,
        set=problem.set,
        problem=problem.name,
        success=False,
        time_denoise_s=0.0,
        time_stitch_s=0.0,
        time_total_s=0.0,
        path_length=None,
        jerk=None,
        failure=failure,
        seed=seed,
        replay=replay_command(problem, planner, seed, options),
    )


def run_problem(problem: Problem, planners: list[Planner], options: Options) -> Iterator[Record]:
    """The records of all planners on one problem, planned with ``options.seed``."""
    seed = options.seed
    try:
        context = Context.build(problem.scene, options.device, seed)
    except ProblemError as e:
        yield from (_failed(problem, p.name, seed, f"invalid problem: {e}", options) for p in planners)
        return
    with context:
        for planner in planners:
            try:
                plan = planner.run(context, options)
            except Exception as e:  # one planner's crash must not end the run
                yield _failed(problem, planner.name, seed, f"error: {type(e).__name__}: {e}", options)
                continue
            failure = plan.failure or judge(context, plan.path)
            ok = failure is None
            yield Record(
                planner=planner.name,
                set=problem.set,
                problem=problem.name,
                success=ok,
                time_denoise_s=plan.time_denoise_s,
                time_stitch_s=plan.time_stitch_s,
                time_total_s=plan.time_total_s,
                path_length=path_length(plan.path) if ok else None,
                jerk=jerk(plan.path) if ok else None,
                failure=failure,
                seed=seed,
                replay=None if ok else replay_command(problem, planner.name, seed, options),
            )


def run(problems: list[Problem], planners: list[Planner], options: Options) -> Iterator[Record]:
    """Every planner on every problem; problem k gets seed ``options.seed + k``."""
    for k, problem in enumerate(problems):
        yield from run_problem(problem, planners, dataclasses.replace(options, seed=options.seed + k))


# ----------------------------------------------------------------------------- tasks and workers


@dataclass(frozen=True)
class Task:
    """One problem and the planners still to run on it, with the problem's seed."""

    problem: Problem
    seed: int
    planners: tuple[str, ...]


def one_robot(problems: list[Problem]) -> None:
    """ValueError if the problems are for more than one robot: one run's planners and prior are one robot's."""
    counts: dict[str, int] = defaultdict(int)
    for p in problems:
        counts[str(Path(p.scene.robot.urdf).resolve()) if p.scene.robot.urdf else "the Panda"] += 1
    if len(counts) > 1:
        found = ", ".join(f"{Path(urdf).name}: {n}" for urdf, n in counts.items())
        raise ValueError(f"--problems: the problems are for {len(counts)} robots ({found}); bench one at a time")


def make_tasks(problems: list[Problem], planners: list[str], seed: int, done: Iterable[tuple] = ()) -> list[Task]:
    """The k-th problem of each set with seed ``seed + k``, and the planners without a record in ``done``
    (:attr:`Record.key`). Seeds count within a set, so a set that grows or a set added to the run leaves
    the other problems' seeds, and so their records, as they were."""
    done = set(done)
    tasks = []
    index: dict[str, int] = defaultdict(int)
    for problem in problems:
        k = index[problem.set]
        index[problem.set] += 1
        todo = tuple(p for p in planners if (problem.set, problem.name, p, seed + k) not in done)
        if todo:
            tasks.append(Task(problem, seed + k, todo))
    return tasks


Resolve = Callable[[str], Planner]


def _task_records(task: Task, options: Options, resolve: Resolve = get_planner) -> Iterator[Record]:
    planners = [resolve(name) for name in task.planners]
    yield from run_problem(task.problem, planners, dataclasses.replace(options, seed=task.seed))


def _one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _worker(conn, options: Options, resolve: Resolve) -> None:
    """A worker process: tasks in, one message per record and ``None`` after each task."""
    _one_thread()
    while (task := conn.recv()) is not None:
        for record in _task_records(task, options, resolve):
            conn.send(record)
        conn.send(None)


PLAN_TIMEOUT = 600.0  # s of wall clock a worker may take for one plan before it is taken for hung


def _start_worker(context, options: Options, resolve: Resolve):
    """A spawned worker process and this end of its pipe."""
    parent, child = context.Pipe()
    process = context.Process(target=_worker, args=(child, options, resolve), daemon=True)
    saved = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = "1"  # read when the child imports torch
    try:
        process.start()
    finally:
        os.environ.pop("OMP_NUM_THREADS") if saved is None else os.environ.update(OMP_NUM_THREADS=saved)
    child.close()
    return parent, process


def _receive(conn) -> tuple[list[Record], bool, bool]:
    """What a worker has sent so far: its records, whether it finished its task, whether its pipe broke."""
    records = []
    try:
        while conn.poll():
            record = conn.recv()
            if record is None:
                return records, True, False
            records.append(record)
    except (EOFError, OSError, ValueError):  # the worker died mid-message
        return records, False, True
    return records, False, False


def _run_processes(
    tasks: list[Task], options: Options, workers: int, resolve: Resolve, plan_timeout: float | None
) -> Iterator[Record]:
    import multiprocessing
    from multiprocessing.connection import wait

    context = multiprocessing.get_context("spawn")
    pending = list(reversed(tasks))
    idle = [_start_worker(context, options, resolve) for _ in range(min(workers, len(tasks)))]
    busy: dict = {}  # connection -> (process, task, planners already reported, time of its last message)
    try:
        while pending or busy:
            while idle and pending:
                conn, process = idle.pop()
                task = pending.pop()
                conn.send(task)
                busy[conn] = (process, task, set(), time.monotonic())
            due = None if plan_timeout is None else min(b[3] for b in busy.values()) + plan_timeout
            wait(
                [*busy, *(b[0].sentinel for b in busy.values())],
                None if due is None else max(due - time.monotonic(), 0),
            )
            for conn, (process, task, reported, last) in list(busy.items()):
                records, finished, broken = _receive(conn)
                if records or finished:
                    last = time.monotonic()
                for record in records:
                    reported.add(record.planner)
                    yield record
                hung = plan_timeout is not None and time.monotonic() - last > plan_timeout
                if finished:
                    del busy[conn]
                    idle.append((conn, process))
                elif broken or hung or not process.is_alive():
                    if hung:
                        process.kill()
                    process.join()
                    failure = (
                        f"error: worker hung (no result in {plan_timeout:g} s), killed"
                        if hung
                        else f"error: worker died (exit code {process.exitcode})"
                    )
                    for name in task.planners:
                        if name not in reported:
                            yield _failed(task.problem, name, task.seed, failure, options)
                    del busy[conn]
                    conn.close()
                    if pending:
                        idle.append(_start_worker(context, options, resolve))
                else:
                    busy[conn] = (process, task, reported, last)
    finally:
        for conn, _ in idle:
            try:
                conn.send(None)
            except OSError:
                pass
        for process, *_ in busy.values():
            process.kill()
        for conn, process in [*idle, *((c, b[0]) for c, b in busy.items())]:
            process.join(timeout=10)
            conn.close()


def _ray_task(task: Task, options: Options, resolve: Resolve) -> list[Record]:
    _one_thread()
    return list(_task_records(task, options, resolve))


def _run_ray(tasks: list[Task], options: Options, address: str, resolve: Resolve) -> Iterator[Record]:
    ray = init_ray(address)
    remote = ray.remote(num_cpus=1, max_retries=0)(_ray_task)
    refs = {remote.remote(task, options, resolve): task for task in tasks}
    while refs:
        (ref,), _ = ray.wait(list(refs), num_returns=1)
        task = refs.pop(ref)
        try:
            yield from ray.get(ref)
        except Exception as e:  # a crashed task or a lost worker: its planners fail, the run goes on
            yield from (
                _failed(task.problem, name, task.seed, f"error: worker died ({type(e).__name__})", options)
                for name in task.planners
            )


def run_tasks(
    tasks: list[Task],
    options: Options,
    workers: int = 1,
    ray_address: str | None = None,
    resolve: Resolve = get_planner,
    plan_timeout: float | None = PLAN_TIMEOUT,
) -> Iterator[Record]:
    """The records of ``tasks``, in the order they finish.

    ``workers`` > 1: that many spawned processes, one torch / OpenMP thread each, one task at
    a time; a worker that sends no record for ``plan_timeout`` seconds of wall clock (None: no
    limit) is killed and replaced, its task's unfinished planners recorded as failures.
    ``ray_address`` (an address, "auto" or "local"): one Ray task per problem (no timeout: a task's
    records come back together, and its time in Ray's queue is not known here). In this process
    (``workers`` 1) nothing can be killed, so there is no timeout either. ``resolve`` maps a planner
    name to a :class:`Planner` (module level, so workers can import it).
    """
    if workers <= 0:
        raise ValueError(f"--workers must be positive, got {workers}")
    if plan_timeout is not None and plan_timeout <= 0:
        raise ValueError(f"the plan timeout must be positive, got {plan_timeout}")
    if ray_address:
        return _run_ray(tasks, options, ray_address, resolve)
    if workers > 1:
        return _run_processes(tasks, options, workers, resolve, plan_timeout)
    return (r for task in tasks for r in _task_records(task, options, resolve))


# ----------------------------------------------------------------------------- tables


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval of a success rate (fractions); ``z`` = 1.96 for 95%."""
    if n <= 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n and n > 0, got {successes} of {n}")
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def success_cell(successes: int, n: int, digits: int = 1) -> tuple[str, str]:
    """Success % and its Wilson 95% interval in %, as text; ("-", "-") when n = 0."""
    if n == 0:
        return "-", "-"
    lo, hi = wilson(successes, n)
    return f"{100 * successes / n:.{digits}f}", f"{100 * lo:.{digits}f}-{100 * hi:.{digits}f}"


def success_by_budget(records: list[Record], budgets: np.ndarray) -> dict[str, np.ndarray]:
    """Per planner, the share of its valid problems solved within each time budget (s): (len(budgets),)."""
    by_planner: dict[str, list[Record]] = defaultdict(list)
    for r in records:
        if not r.invalid:
            by_planner[r.planner].append(r)
    budgets = np.asarray(budgets, dtype=float)
    out = {}
    for planner, rs in by_planner.items():
        times = np.array([r.time_total_s for r in rs if r.success])
        out[planner] = (times[:, None] <= budgets[None]).sum(0) / len(rs) if len(times) else np.zeros(len(budgets))
    return out


def _stat(values: list[float], q: float) -> str:
    return f"{np.percentile(values, q):.3f}" if values else "-"


COLUMNS = (
    "planner",
    "n",
    "success %",
    "95% CI",
    "denoise med",
    "denoise p90",
    "stitch med",
    "stitch p90",
    "total med",
    "total p90",
    "length med",
    "jerk med",
)


def summary_rows(records: list[Record]) -> dict[str, list[tuple[str, ...]]]:
    """Per problem set, one row per planner (in first-seen order) with the :data:`COLUMNS`.

    Times are over all problems the planner ran on (a failure's time counts);
    path length and jerk over its successes. Invalid problems are left out, so a set
    with no valid problem has no rows.
    """
    by_set: dict[str, dict[str, list[Record]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        if not r.invalid:
            by_set[r.set][r.planner].append(r)
    tables = {}
    for name, by_planner in by_set.items():
        rows = []
        for planner, rs in by_planner.items():
            good = [r for r in rs if r.success]
            times = {k: [getattr(r, f"time_{k}_s") for r in rs] for k in ("denoise", "stitch", "total")}
            rows.append(
                (
                    planner,
                    str(len(rs)),
                    *success_cell(len(good), len(rs)),
                    _stat(times["denoise"], 50),
                    _stat(times["denoise"], 90),
                    _stat(times["stitch"], 50),
                    _stat(times["stitch"], 90),
                    _stat(times["total"], 50),
                    _stat(times["total"], 90),
                    _stat([r.path_length for r in good], 50),
                    f"{np.median([r.jerk for r in good]):.0f}" if good else "-",
                )
            )
        tables[name] = rows
    return tables


def _invalid_problems(records: list[Record]) -> dict[str, list[str]]:
    out: dict[str, list[str]] = defaultdict(list)
    for s, p in sorted({(r.set, r.problem) for r in records if r.invalid}):
        out[s].append(p)
    return out


def format_tables(records: list[Record]) -> str:
    """Markdown tables, one per problem set (times in seconds, length in rad, jerk in rad/s^3;
    success with its Wilson 95% interval, in %)."""
    out = []
    invalid = _invalid_problems(records)
    tables = summary_rows(records)
    for name in dict.fromkeys(r.set for r in records):
        out.append(f"### {name}\n")
        if name in tables:
            out.append("| " + " | ".join(COLUMNS) + " |")
            out.append("|" + "---|" * len(COLUMNS))
            out.extend("| " + " | ".join(row) + " |" for row in tables[name])
        else:
            out.append("no valid problem: nothing to rate")
        if invalid.get(name):
            out.append(f"\n{len(invalid[name])} invalid problem(s) left out: {', '.join(invalid[name])}")
        out.append("")
    return "\n".join(out)


def paper_tables(records: list[Record]) -> str:
    """The paper's two tables from benchmark records, as markdown.

    Table I: success % of each planner (rows) on each problem set (columns), each with its
    Wilson 95% interval in brackets. Table II: over all sets, median time of denoising,
    stitching and in total (s), and the median path length (rad) and jerk (rad/s^3) of the
    successful paths. A set with no valid problem is named below Table I, not rated.
    """
    valid = [r for r in records if not r.invalid]
    sets = list(dict.fromkeys(r.set for r in records))
    planners = list(dict.fromkeys(r.planner for r in records))
    cell: dict[tuple[str, str], list[Record]] = defaultdict(list)
    for r in valid:
        cell[(r.planner, r.set)].append(r)
    count = {s: len({r.problem for r in valid if r.set == s}) for s in sets}

    def rate(rs: list[Record], digits: int) -> str:
        share, interval = success_cell(sum(r.success for r in rs), len(rs), digits)
        return share if share == "-" else f"{share} [{interval}]"

    lines = [
        "| planner | " + " | ".join(f"{s} (n={count[s]})" for s in sets) + " | all |",
        "|---|" + "---|" * (len(sets) + 1),
    ]
    for p in planners:
        lines.append(
            f"| {p} | "
            + " | ".join(rate(cell[(p, s)], 0) for s in sets)
            + f" | {rate([r for s in sets for r in cell[(p, s)]], 1)} |"
        )
    invalid = _invalid_problems(records)
    for s in sets:
        if count[s] == 0:
            lines.append(f"\n{s}: no valid problem ({len(invalid[s])} invalid), not rated")
    lines += [
        "",
        "| planner | denoise med (s) | stitch med (s) | total med (s) | total p90 (s) | length med (rad) "
        "| jerk med (rad/s^3) |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in planners:
        rs = [r for r in valid if r.planner == p]
        good = [r for r in rs if r.success]
        lines.append(
            f"| {p} | {_stat([r.time_denoise_s for r in rs], 50)} | {_stat([r.time_stitch_s for r in rs], 50)} "
            f"| {_stat([r.time_total_s for r in rs], 50)} | {_stat([r.time_total_s for r in rs], 90)} "
            f"| {_stat([r.path_length for r in good], 50)} | "
            + (f"{np.median([r.jerk for r in good]):.0f} |" if good else "- |")
        )
    return "\n".join(lines)


def format_replays(records: list[Record], limit: int = 20) -> str:
    """The failures (invalid problems left out) with the app command that replays each; the first ``limit``."""
    failed = [r for r in records if not r.success and not r.invalid and r.replay]
    if not failed:
        return ""
    lines = [f"{len(failed)} failure(s); replay one in the app (add --headless --record OUT.rrd to record it):"]
    for r in failed[:limit]:
        lines += [f"  {r.set}/{r.problem} {r.planner} (seed {r.seed}): {r.failure}", f"    {r.replay}"]
    if len(failed) > limit:
        lines.append(f"  ... and {len(failed) - limit} more (each record's replay field in --json)")
    return "\n".join(lines)


RECORD_FIELDS = tuple(f.name for f in dataclasses.fields(Record))
# Each field's type, from Record's annotations: what the tables and plots take (a median, a sum of successes).
_RECORD_TYPES = typing.get_type_hints(Record)
_TYPE_NAMES = {bool: "true or false", int: "a whole number", float: "a finite number", str: "a string"}


def _field_is_wrong(value: object, hint: object) -> str | None:
    """None where a record field's value fits its annotation, else what it must be (for the message)."""
    kinds = typing.get_args(hint) or (hint,)
    nullable = type(None) in kinds
    (kind,) = (k for k in kinds if k is not type(None))
    if value is None:
        right = nullable
    elif kind in (bool, str):
        right = isinstance(value, kind)
    else:  # a number: never a boolean (which Python counts as one), and finite
        number = isinstance(value, int if kind is int else (int, float)) and not isinstance(value, bool)
        right = number and math.isfinite(value)
    return None if right else _TYPE_NAMES[kind] + (" or null" if nullable else "")


def read_run(path) -> tuple[list[Record], dict | None]:
    """Records and run options (:func:`run_options`; None in a file without them) from a ``bench --json`` file.

    ValueError, naming the file and what is wrong, for a file that is not one; OSError if it cannot be read."""
    try:
        data = json.loads(Path(path).read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:  # RecursionError: nested too deeply
        raise ValueError(f"{path}: not JSON ({e})") from None
    if not isinstance(data, dict) or not isinstance(data.get("records"), list):
        raise ValueError(f"{path}: not a bench --json file (an object whose 'records' is a list)")
    for i, r in enumerate(data["records"]):
        fields = set(r) if isinstance(r, dict) else set()
        if fields != set(RECORD_FIELDS):
            wrong = [f"without {f!r}" for f in RECORD_FIELDS if f not in fields]
            wrong += [f"with unknown {f!r}" for f in sorted(fields - set(RECORD_FIELDS))]
            raise ValueError(f"{path}: record {i} is not a bench record ({', '.join(wrong) or 'not an object'})")
        for name, hint in _RECORD_TYPES.items():
            if wanted := _field_is_wrong(r[name], hint):
                raise ValueError(f"{path}: record {i}: {name} must be {wanted}, got {json.dumps(r[name])[:40]}")
    options = data.get("options")
    if isinstance(options, dict):  # a file written before the sampler's levers ran with these
        options = {**LEVERS_UNNAMED, **options}
    return [Record(**r) for r in data["records"]], options


def read_records(path) -> list[Record]:
    """Records from a ``bench --json`` file."""
    return read_run(path)[0]


def combine_runs(paths: list, renames: dict[str, dict[str, str]] | None = None) -> list[Record]:
    """The records of several ``bench --json`` files, one list, with planners renamed per file
    (``renames[path] = {old: new}``, e.g. the waypoint planner run with another model). A (planner, set,
    problem, seed) found in two files is refused: which of the two would count is not clear."""
    renames = {str(k): v for k, v in (renames or {}).items()}
    unknown = sorted(set(renames) - {str(p) for p in paths})
    if unknown:
        raise ValueError(f"renames name files that are not read: {', '.join(unknown)}")
    combined: dict[tuple, tuple[str, Record]] = {}
    for path in paths:
        records = read_records(path)
        names = renames.get(str(path), {})
        missing = sorted(set(names) - {r.planner for r in records})
        if missing:
            raise ValueError(f"{path}: no records of planner(s) {', '.join(missing)} to rename")
        for r in records:
            r = dataclasses.replace(r, planner=names.get(r.planner, r.planner))
            if r.key in combined:
                raise ValueError(
                    f"planner {r.planner!r} on {r.set}/{r.problem} (seed {r.seed}) is in both "
                    f"{combined[r.key][0]} and {path}: rename one file's planner"
                )
            combined[r.key] = (str(path), r)
    return [r for _, r in combined.values()]


def write_run(path, records: list[Record], options: dict) -> None:
    """``{"options": ..., "records": [...]}``, replacing ``path`` atomically."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")  # the sibling that check_writable probes
    tmp.write_text(json.dumps({"options": options, "records": [r.to_dict() for r in records]}, indent=1))
    tmp.replace(path)


def resume_run(path: Path, options: dict) -> list[Record]:
    """The records a run with these :func:`run_options` keeps from ``path``: those there, or none for a new file.

    ValueError, naming the file, if it cannot be written, is not a ``bench --json`` file or was written with
    other options: its records would not be those of this run."""
    check_writable(path, "--json", example="run.json")
    try:
        records, previous = read_run(path) if path.exists() else ([], None)
    except OSError as e:
        raise ValueError(f"{path}: cannot read ({e.strerror or e})") from None
    if previous is not None and previous != options:
        changed = ", ".join(
            f"{k}: {previous.get(k)} there, {v} here" for k, v in options.items() if previous.get(k) != v
        )
        raise ValueError(f"{path}: written with other options ({changed}); use another --json")
    return records


def run_options(options: Options) -> dict:
    """The options a resumed run must share with the records it continues (not seed, device)."""
    return {
        "samples": options.samples,
        "scale": options.scale,
        "steps": options.steps,
        "rrt_time": options.rrt_time,
        "stitch_time": options.stitch_time,
        "smooth": options.smooth,
        "gaussian_samples": options.gaussian_samples,
        "gaussian_std": options.gaussian_std,
        "checkpoints": {k: checkpoint_id(v) for k, v in sorted((options.checkpoints or {}).items())},
        "clock": str(options.clock),
        **{name: getattr(options, name) for _, name, _, _ in SAMPLER_FLAGS},
    }


def checkpoint_id(path) -> str:
    """A checkpoint by its file name and content (``gpd_panda.pt sha256:0123abcd...``), not by where it lies: a run
    resumes in another checkout with the same checkpoint, and not with another checkpoint of the same name."""
    path = Path(path)
    if not path.is_file():
        return str(path)  # compared as given; loading the model reports what is wrong with it
    return f"{path.name} sha256:{hashlib.sha256(path.read_bytes()).hexdigest()[:16]}"
