"""``python -m gpd_viz <command>`` (also installed as ``gpd-viz``).

Exit codes (:mod:`gpd_viz.exit_codes`): 0 success, 1 the command ran and found a
problem (e.g. invalid problems), 2 bad input (unreadable file, bad option).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING

from .clock import Clock
from .exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_PROBLEM, EXIT_USAGE

if TYPE_CHECKING:
    from .planners import Options


def _check(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from .collision import ExactChecker
    from .importers import load_problems
    from .scene import SceneError
    from .validity import check_problem

    errors: list = []
    problems = [p for path in args.paths for p in load_problems(path, errors)]
    for e in errors:
        print(f"error: {e}", file=sys.stderr)
    counts: dict[str, list[int]] = defaultdict(lambda: [0, 0])
    invalid: list[str] = []
    for problem in tqdm(problems, desc="checking", unit="problem", disable=args.quiet or None, file=sys.stderr):
        counts[problem.set][1] += 1
        try:
            with ExactChecker(problem.scene) as checker:
                report = check_problem(problem.scene, checker)
        except SceneError as e:  # a field only the robot can judge (a link name): this problem is not valid
            tqdm.write(f"error: {e}", file=sys.stderr)
            continue
        except ValueError as e:  # a robot that pybullet cannot load (its URDF names the file)
            tqdm.write(f"error: {problem.scene.source}: {e}", file=sys.stderr)
            continue
        if report.valid:
            counts[problem.set][0] += 1
        else:
            invalid.extend(
                f"invalid {problem.set}/{problem.name} ({problem.scene.source}): {m}" for m in report.messages()
            )
    for line in invalid:
        print(line)
    for name, (good, total) in counts.items():
        print(f"{name}: {good}/{total} valid")
    good = sum(c[0] for c in counts.values())
    total = sum(c[1] for c in counts.values()) + len(errors)
    print(f"valid: {good}/{total}")
    return EXIT_OK if good == total else EXIT_PROBLEM


def _datagen(args: argparse.Namespace) -> int:
    from .data.generate import GenConfig, run
    from .robot_card import load_card

    try:
        config = GenConfig(
            families=tuple(f.strip() for f in args.families.split(",") if f.strip()),
            scenes=args.scenes,
            problems_per_scene=args.problems_per_scene,
            shard_size=args.shard_size,
            seed=args.seed,
            time_limit=args.time_limit,
            finger_opening=args.finger_opening,
            clock=args.clock,
            robot=args.robot,
        )
        if args.robot is not None:
            load_card(args.robot)  # a missing or broken robot folder stops the command before --out is made
        t0 = time.perf_counter()
        summary = run(config, args.out, args.workers, args.ray_address, progress=not args.quiet)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    seconds = time.perf_counter() - t0
    accepted = summary.get("accepted", 0)
    tried = sum(summary.get(k, 0) for k in ("accepted", "plan_failed", "fit_collides", "jerk"))
    print(
        f"{args.out}: {summary.get('shards', 0)}/{config.shards} shards, {summary.get('scenes', 0)} scenes, "
        f"{accepted} accepted of {tried} problems"
    )
    for key in ("plan_failed", "fit_collides", "jerk", "scene_without_tasks"):
        print(f"  rejected {key}: {summary.get(key, 0)}")
    print(f"  repaired then accepted: {summary.get('repaired', 0)}")
    if "fit_error_max" in summary:
        print(f"  fit error (rad): max {summary['fit_error_max']:.4f}, p99 {summary['fit_error_p99']:.4f}")
    print(
        f"  this run: {seconds:.0f} s; generation time over all shards {summary.get('seconds', 0):.0f} worker-s, "
        f"{accepted / max(summary.get('seconds', 1e-9), 1e-9):.2f} accepted per worker-s"
    )
    return EXIT_OK


def _pack(args: argparse.Namespace) -> int:
    from .data.packing import pack, read_part

    try:
        parts = pack(args.folder)
    except (FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    for path in parts:
        part = read_part(path)
        print(
            f"{path}: {len(part['scene_id'])} trajectories of {len(part['shards'])} shards, "
            f"{path.stat().st_size / 2**20:.1f} MB"
        )
    if not parts:
        print(f"{args.folder}: no finished shards to pack")
    return EXIT_OK


def _robot_prepare(args: argparse.Namespace) -> int:
    from .robot_card import prepare_robot

    try:
        prepare_robot(Path(args.urdf), Path(args.out), excess=args.excess, tool_link=args.tool_link)
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    return EXIT_OK


def _add_robot(commands) -> None:
    robot = commands.add_parser("robot", help="prepare another arm: its collision spheres and card")
    actions = robot.add_subparsers(dest="action", required=True, metavar="action")
    prepare = actions.add_parser(
        "prepare",
        help="fit a URDF's collision spheres, estimate its self-collision pairs, write its card",
        description="Writes OUT/robot.json (joints, limits, tool link, fingers, ready pose, sphere counts), "
        "OUT/spheres.json and OUT/spheres.txt (the fit's report). Scenes name the folder as robot.card, and "
        "datagen takes it as --robot.",
    )
    prepare.add_argument("urdf", help="the arm's URDF: a serial chain of revolute joints")
    prepare.add_argument("--out", required=True, help="the robot's folder, e.g. robots/iiwa")
    prepare.add_argument("--tool-link", default=None, help="the link pose goals refer to (default: the URDF's last)")
    prepare.add_argument(
        "--excess",
        type=float,
        default=None,
        help="obstacle spheres within this many m of the hulls (0.01: the Panda's 1 cm model; slower to fit and "
        "to plan with); default: the coarse self set, as the Panda's default model",
    )
    prepare.set_defaults(run=_robot_prepare)


def _add_pack(commands) -> None:
    pack = commands.add_parser(
        "pack",
        help="move a data set's finished shards into compact part files (about 120 bytes a trajectory)",
        description="Packs every finished shard_*.npz of a datagen folder into part_NNN.npz files that hold the "
        "control points (quantised to 16 bits per joint), scene ids and outcome counts, and deletes the shards. "
        "datagen counts packed shards as finished and train reads parts, so a data set can grow over several "
        "sittings and be kept in git.",
    )
    pack.add_argument("folder", help="a datagen --out folder")
    pack.set_defaults(run=_pack)


def _testset(args: argparse.Namespace) -> int:
    from .data.scenegen import ALL_FAMILIES
    from .data.testset import TEST_SEED_BASE, VALIDATION_SEED_BASE, make_test_set
    from .ompl_planner import PLANNERS as OMPL_PLANNERS
    from .robot_card import load_card
    from .writable import check_writable

    families = tuple(f.strip() for f in args.families.split(",") if f.strip())
    unknown = [f for f in families if f not in ALL_FAMILIES]
    problem = (
        f"--families {args.families!r} names no family; choose from {', '.join(ALL_FAMILIES)}"
        if not families
        else f"unknown family {', '.join(unknown)}; choose from {', '.join(ALL_FAMILIES)}"
        if unknown
        else "--per-family must be positive"
        if args.per_family <= 0
        else f"--time-limit must be positive, got {args.time_limit}"
        if not args.time_limit > 0  # not <= 0, which NaN passes
        else f"unknown --planner {args.planner!r}; choose from {', '.join(OMPL_PLANNERS)}"
        if args.planner not in OMPL_PLANNERS
        else None
    )
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return EXIT_USAGE
    out = Path(args.out)
    try:
        if args.robot is not None:
            load_card(args.robot)  # a missing or broken robot folder stops the command before anything is written
        check_writable(out, "--out", folder=True)  # now, rather than after planning the first problem
        solvable = make_test_set(
            out,
            args.per_family,
            families,
            args.time_limit,
            progress=not args.quiet,
            planner=args.planner,
            solvable_only=args.solvable_only,
            clock=args.clock,
            seed_base=VALIDATION_SEED_BASE if args.validation else TEST_SEED_BASE,
            robot=args.robot,
        )
    except (OSError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    for family in families:
        print(f"{family}: {solvable.get(family, 0)}/{args.per_family} known solvable")
    return EXIT_OK


def _bench_setup(args: argparse.Namespace) -> tuple[list, Options, list]:
    """The planners, options and problems of a bench run, checked before its first plan: ValueError or
    FileNotFoundError for bad ones."""
    import math

    from .diffusion.train import resolve_device
    from .planners import (
        SAMPLER_FLAGS,
        Context,
        Options,
        ProblemError,
        checkpoint_paths,
        diffusion_steps,
        get_planner,
        load_model,
    )

    planners = [get_planner(n.strip()) for n in args.planners.split(",") if n.strip()]
    if not planners:
        raise ValueError("--planners names no planner")
    for flag, value in (
        ("--limit", args.limit),
        ("--samples", args.samples),
        ("--workers", args.workers),
        ("--steps", args.steps),
        ("--rrt-time", args.rrt_time),
        ("--plan-timeout", args.plan_timeout),
    ):
        if value is not None and not 0 < value < math.inf:  # nan compares false, so it is refused too
            raise ValueError(f"{flag} must be positive and finite, got {value}")
    options = Options(
        samples=args.samples,
        seed=args.seed,
        rrt_time=args.rrt_time,
        # train's check: a device torch does not know, or one this machine lacks, is refused
        device=str(resolve_device(args.device, None)),
        checkpoints=checkpoint_paths(args.checkpoint, args.waypoint_checkpoint),
        steps=args.steps,
        clock=args.clock,
        **{name: getattr(args, name) for _, name, _, _ in SAMPLER_FLAGS},
    )
    problems = _bench_problems(args)
    diffusion = {p.space: p for p in planners if p.space}  # one planner per model
    for space in diffusion:
        # a missing or wrong checkpoint stops the run before it starts
        model = load_model(space, options, problems[0].scene.robot)
        if args.steps is not None and args.steps > len(model.schedule.betas):
            raise ValueError(
                f"--steps {args.steps}: more than the {space} model's {len(model.schedule.betas)} diffusion steps"
            )
    for problem in problems if diffusion else ():
        try:
            context = Context.build(problem.scene, options.device, options.seed)
        except ProblemError:  # its plans are recorded as an invalid problem's; the next problem will do
            continue
        with context:  # diffusion_steps checks the prior against the robot's joints, as each plan would
            for planner in diffusion.values():
                diffusion_steps(planner, context, options)
        break
    return planners, options, problems


def _bench_problems(args: argparse.Namespace) -> list:
    """The problems of ``--problems``, at most ``--limit`` per set, all for one robot. ValueError naming every file
    that cannot be read: a run without them would leave them out of its tables."""
    from .bench import one_robot
    from .importers import first_of_each_set, load_problems

    errors: list = []
    problems = [p for path in args.problems for p in first_of_each_set(load_problems(path, errors), args.limit)]
    if errors:
        raise ValueError("; ".join(map(str, errors)))
    if not problems:
        raise ValueError("no problems to run")
    one_robot(problems)
    return problems


def _bench(args: argparse.Namespace) -> int:

    from tqdm import tqdm

    from .bench import (
        format_replays,
        format_tables,
        make_tasks,
        resume_run,
        run_options,
        run_tasks,
        write_run,
    )

    out = Path(args.json) if args.json else None
    try:
        planners, options, problems = _bench_setup(args)
        settings = run_options(options)
        records = [] if out is None else resume_run(out, settings)  # resume: run only what the file lacks
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    tasks = make_tasks(problems, [p.name for p in planners], args.seed, (r.key for r in records))
    total = len(problems) * len(planners)
    todo = sum(len(t.planners) for t in tasks)
    bar = tqdm(
        total=total,
        initial=total - todo,
        desc="bench",
        unit="plan",
        disable=args.quiet or None,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    failures = 0
    try:
        for record in run_tasks(tasks, options, args.workers, args.ray_address, plan_timeout=args.plan_timeout):
            records.append(record)
            failures += not record.success
            bar.update()
            bar.set_postfix_str(f"{record.set}/{record.problem} {record.planner}, {failures} failed")
            if out is not None:  # after every record, so an interrupted run keeps what it finished
                write_run(out, records, settings)
    except ValueError as e:  # e.g. --ray-address without Ray
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    finally:
        bar.close()
    if todo < total:
        print(f"{out}: {total - todo} of {total} plans were there already; ran {todo}", file=sys.stderr)
    print(format_tables(records))
    if replays := format_replays(records):
        print(replays)
    return EXIT_OK


def _add_clock(parser: argparse.ArgumentParser, help: str) -> None:
    """``--clock {wall,cpu}``, wall by default (:mod:`gpd_viz.clock`)."""
    parser.add_argument("--clock", choices=[str(c) for c in Clock], default=str(Clock.WALL), help=help)


def _add_check(commands) -> None:
    check = commands.add_parser(
        "check",
        help="validate scene files or benchmark folders and judge their start and goal",
        description="Load scene .json files, MoveIt (MotionBenchMaker) folders or robometrics .yaml files, "
        "validate them, and count the problems whose start and goal are valid under the exact "
        "pybullet checker. The last line is 'valid: N/M'.",
    )
    check.add_argument("paths", nargs="+", metavar="PATH", help="scene file, problem file or folder")
    check.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    check.set_defaults(run=_check)


def _add_datagen(commands) -> None:
    gen = commands.add_parser(
        "datagen",
        help="generate expert trajectories for training (sharded, resumable, parallel)",
        description="MπNets-style scenes, OMPL expert paths fitted to 8 control points and judged by the exact "
        "checker, written as shards to --out. Re-running the same command resumes.",
    )
    gen.add_argument("--out", required=True, help="output folder")
    gen.add_argument("--scenes", type=int, default=5000)
    gen.add_argument("--problems-per-scene", type=int, default=12)
    gen.add_argument("--shard-size", type=int, default=20, help="scenes per shard")
    gen.add_argument(
        "--families",
        default="tabletop,cubby,merged_cubby,dresser",
        help="any of the plain, hard (_hard) and wide (bookshelf, box, table_pick) families; a hard family's "
        "problems are task to task between two regions",
    )
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--time-limit", type=float, default=1.0, help="OMPL seconds per problem")
    _add_clock(
        gen,
        "what --time-limit counts: wall-clock seconds (default) or each worker's CPU seconds, so that a "
        "loaded machine rejects no more problems than a quiet one",
    )
    gen.add_argument("--finger-opening", type=float, default=0.04)
    gen.add_argument(
        "--robot", default=None, help="a prepared robot's folder (python -m gpd_viz robot prepare); default: the Panda"
    )
    gen.add_argument("--workers", type=int, default=os.cpu_count() or 1, help="local processes")
    gen.add_argument(
        "--ray-address", default=None, help="run on a Ray cluster: an address, 'auto', or 'local' for a local one"
    )
    gen.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    gen.set_defaults(run=_datagen)


def _add_testset(commands) -> None:
    test = commands.add_parser(
        "testset",
        help="write held-out test problems as scene files, per family (resumable)",
        description="Held-out problems as scene files, out/<family>/<family>_NNNN.json, each with meta.solvable "
        "and meta.solvable_by (planner and time). Files already there are kept, so re-running the same "
        "command resumes. Hard sets: --families tabletop_hard,cubby_hard,merged_cubby_hard,dresser_hard "
        "--time-limit 30 --solvable-only.",
    )
    test.add_argument("--out", default="scenes/heldout")
    test.add_argument("--per-family", type=int, default=100)
    test.add_argument(
        "--families",
        default="tabletop,cubby,merged_cubby,dresser",
        help="plain: tabletop, cubby, merged_cubby, dresser; hard: the same with _hard; "
        "wide: bookshelf, box, table_pick",
    )
    test.add_argument(
        "--validation",
        action="store_true",
        help="a validation set, for tuning and choosing models: seeds apart from every test and training seed",
    )
    test.add_argument("--time-limit", type=float, default=5.0, help="planner seconds for the solvable flag")
    test.add_argument(
        "--robot", default=None, help="a prepared robot's folder (python -m gpd_viz robot prepare); default: the Panda"
    )
    test.add_argument(
        "--planner", default="rrt-connect", help="OMPL planner for the solvable flag: rrt-connect, bit-star, rrt-star"
    )
    _add_clock(test, "what --time-limit counts: wall-clock seconds (default) or CPU seconds of this process")
    test.add_argument(
        "--solvable-only",
        action="store_true",
        help="keep only problems proven solvable (an unproven one is replaced by the next seed)",
    )
    test.add_argument("-q", "--quiet", action="store_true")
    test.set_defaults(run=_testset)


def _add_bench(commands) -> None:
    from .planners import add_sampler_arguments

    bench = commands.add_parser(
        "bench",
        help="run planners on benchmark problems and print success, time, length and jerk",
        description="Every planner on every problem, each result judged by the exact checker (collision-free, "
        "within limits, goal reached: joints within 0.01 rad, or 1 cm and 15 degrees for pose goals). "
        "Prints one table per problem set, then the failures, each with the app command that replays it.",
    )
    bench.add_argument(
        "--problems",
        nargs="+",
        required=True,
        metavar="PATH",
        help="scene files, held-out folders, MotionBenchMaker folders, robometrics files",
    )
    bench.add_argument(
        "--planners",
        default="gpd,gpds,rrt-connect",
        help="comma-separated: pd, gpd, gpd-7g, gpds, pds, gs, waypoint, rrt-connect",
    )
    bench.add_argument("--limit", type=int, default=None, help="at most N problems per problem set")
    bench.add_argument("--seed", type=int, default=0, help="problem k of each set is planned with seed S + k")
    bench.add_argument("--samples", type=int, default=32, help="samples per guide")
    bench.add_argument("--rrt-time", type=float, default=2.0, help="time limit of rrt-connect, s")
    _add_clock(
        bench,
        "what time limits and recorded times count: wall-clock seconds (default) or each planning "
        "process's CPU seconds, which a loaded machine does not take away",
    )
    bench.add_argument("--checkpoint", default=None, help="polynomial checkpoint (default: the shipped one)")
    bench.add_argument("--waypoint-checkpoint", default=None, help="waypoint checkpoint (default: the shipped one)")
    bench.add_argument("--device", default="cpu", help="cpu (default), cuda, cuda:N, or auto: CUDA when available")
    bench.add_argument(
        "--steps",
        type=int,
        default=None,
        help="diffusion steps, the model's schedule respaced (default: the model's T)",
    )
    add_sampler_arguments(bench)
    bench.add_argument(
        "--json",
        default=None,
        metavar="OUT",
        help='write {"options": ..., "records": [...]} here after every plan; if OUT exists, '
        "the run resumes: (problem, planner, seed) already recorded are skipped",
    )
    bench.add_argument("--workers", type=int, default=1, help="local processes, one thread each, one problem per task")
    bench.add_argument(
        "--plan-timeout",
        type=float,
        default=600.0,
        help="with --workers 2 or more: a worker without a result for this many wall-clock seconds is killed, "
        "its problem's unfinished plans recorded as failures (default: %(default)s)",
    )
    bench.add_argument(
        "--ray-address",
        default=None,
        help="run on a Ray cluster: an address, 'auto', or 'local' for a local one (pip install 'gpd_viz[ray]')",
    )
    bench.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    bench.set_defaults(run=_bench)


def _add_app(commands) -> None:
    from .viz import command

    app = commands.add_parser(
        "app",
        help="the web app: watch and debug a plan in the browser, or record it headless for Rerun",
        description=command.DESCRIPTION,
    )
    command.add_arguments(app)
    app.set_defaults(run=lambda args: command.run(command.check(app, args)))


def _add_reports(commands) -> None:
    """The commands that read bench records: each module brings its own options and runner."""
    from . import plots, sweep, tables

    for name, module, help in (
        ("tables", tables, "the paper's Tables I and II and claims C1-C4 from bench records"),
        ("plot", plots, "success against planning-time budget from bench records (a PNG)"),
        ("sweep", sweep, "gpd and gpds success against diffusion steps T or samples per guide"),
    ):
        parser = commands.add_parser(name, help=help, description=module.__doc__.split("\n\n")[0])
        module.add_arguments(parser)
        parser.set_defaults(run=module.run)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gpd-viz", description="Guided Polynomial Diffusion motion planning")
    commands = parser.add_subparsers(dest="command", required=True, metavar="command")
    for add in (_add_app, _add_check, _add_datagen, _add_pack, _add_testset, _add_bench, _add_reports, _add_robot):
        add(commands)
    from .diffusion.train import register as register_train

    register_train(commands)
    return parser


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    import signal
    import threading

    from .scene import SceneError

    args = build_parser().parse_args(argv)
    main_thread = threading.current_thread() is threading.main_thread()
    # A SIGTERM (kill, a job scheduler) stops a command as Ctrl-C does, so that it stops its workers too;
    # a caller's own handler (main called in-process) is put back afterwards.
    previous = signal.signal(signal.SIGTERM, _interrupt) if main_thread else None
    try:
        return args.run(args)
    except SceneError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
