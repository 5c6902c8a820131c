"""The app's command line: ``python -m gpd_viz app`` (``gpd-viz app``; ``python app.py`` in a clone).

It serves a scene and the planner's every diffusion step to a web browser (viser). ``--headless --record
OUT.rrd`` plans once, writes a Rerun recording and exits; ``--rerun-connect [URL]`` / ``--rerun-serve [PORT]``
stream every run to a Rerun viewer as it runs. Parsing imports neither torch nor viser, so ``--help`` and
usage errors come at once.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
from pathlib import Path

from ..planners import APP_PLANNERS, SAMPLER_FLAGS, add_sampler_arguments

DESCRIPTION = (
    "Serve a scene and the GPD planner's every diffusion step to a web browser (viser), or record a plan for Rerun."
)
RERUN_URL = "rerun+http://127.0.0.1:9876/proxy"  # Rerun's own default: where `rerun` listens


def port_number(text: str) -> int:
    port = int(text)
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a port number (1-65535)")
    return port


def _add_problem_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--scene",
        type=Path,
        default=None,
        help="problem to show first: a bundled scene by name (cubby, dresser, ...), a scene .json, a MoveIt "
        "requestNNNN.yaml (its sceneNNNN.yaml beside it), a robometrics .yaml or a folder of problems; for a set, "
        "the dropdown lists its problems (default: the bundled dresser)",
    )
    parser.add_argument(
        "--records",
        type=Path,
        default=None,
        metavar="RECORDS.json",
        help="browse a benchmark's failures (bench --json output): filter them, open one ready to Run, step "
        "with Next and Previous; the app starts on the first",
    )
    parser.add_argument(
        "--problem", default=None, help="which problem of a set: its name (0007, box_panda/0007) or 0-based index"
    )
    parser.add_argument(
        "--scenes-dir",
        type=Path,
        default=None,
        help="folder whose *.json files the scene dropdown lists (default: the bundled scenes)",
    )


def _add_planner_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--planner", choices=APP_PLANNERS, default="gpd", help="planner (default: %(default)s)")
    parser.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="polynomial prior checkpoint (default: the shipped gpd_panda.pt, or the one in $GPD_VIZ_CHECKPOINTS)",
    )
    parser.add_argument(
        "--waypoint-checkpoint",
        type=Path,
        default=None,
        help="waypoint-space model for the waypoint planner (default: the shipped waypoint_panda.pt, or the one "
        "in $GPD_VIZ_CHECKPOINTS)",
    )
    parser.add_argument("--seed", type=int, default=0, help="sampling seed (default: %(default)s)")
    parser.add_argument("--samples", type=int, default=32, help="samples per guide (default: %(default)s)")
    parser.add_argument(
        "--steps", type=int, default=None, help="diffusion steps T (default: the model's; fewer respace its schedule)"
    )
    add_sampler_arguments(parser)


def _add_output_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default: %(default)s, this machine only)"
    )
    parser.add_argument("--port", type=port_number, default=8080, help="port to listen on (default: %(default)s)")
    parser.add_argument(
        "--recordings-dir",
        type=Path,
        default=Path("recordings"),
        help="the only folder where the browser's Save button writes recordings (default: %(default)s)",
    )
    parser.add_argument(
        "--record",
        type=Path,
        default=None,
        metavar="OUT.rrd",
        help="with --headless: plan once, write this Rerun recording and exit",
    )
    parser.add_argument(
        "--headless", action="store_true", help="no server: plan once, write --record and/or stream to Rerun, exit"
    )
    rerun = parser.add_argument_group("streaming to Rerun (every run, as it runs; with or without --headless)")
    rerun.add_argument(
        "--rerun-connect", nargs="?", const=RERUN_URL, metavar="URL", help="to the viewer at URL (default: %(const)s)"
    )
    rerun.add_argument(
        "--rerun-serve",
        nargs="?",
        const=9090,
        type=port_number,
        metavar="PORT",
        help="serve Rerun's web viewer on PORT (default: %(const)s)",
    )
    rerun.add_argument(
        "--rerun-grpc-port", type=port_number, default=9876, help="--rerun-serve's gRPC port (default: %(default)s)"
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The app's options, on ``parser``."""
    _add_problem_arguments(parser)
    _add_planner_arguments(parser)
    _add_output_arguments(parser)


def check(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.Namespace:
    """``args``, with ``--rerun-connect`` as a gRPC URL; ``parser.error`` for options that do not go together."""
    live = args.rerun_connect is not None or args.rerun_serve is not None
    if args.record is not None and not args.headless:
        parser.error("--headless and --record go together")
    if args.headless and args.record is None and not live:
        parser.error("--headless needs --record, --rerun-connect or --rerun-serve")
    if args.rerun_connect is not None and args.rerun_serve is not None:
        parser.error("--rerun-connect and --rerun-serve: pick one")
    if args.rerun_connect is not None:
        from .live import grpc_url

        try:
            args.rerun_connect = grpc_url(args.rerun_connect)
        except ValueError as e:
            parser.error(f"--rerun-connect: {e}")
    if args.records is not None and args.headless:
        parser.error("--records is for the app in a browser: leave out --headless")
    if args.samples < 1:
        parser.error("--samples must be at least 1")
    if args.steps is not None and args.steps < 1:
        parser.error("--steps must be at least 1")
    return args


def run(args: argparse.Namespace) -> int:
    """Serve until interrupted, or plan once headless, as ``args`` (checked by :func:`check`) say; the exit status."""
    from ..bundled import find_scene, scenes_dir
    from ..exit_codes import EXIT_USAGE
    from ..planners import Options, checkpoint_paths
    from .live import LiveError, open_live

    checkpoints = checkpoint_paths(args.checkpoint, args.waypoint_checkpoint)
    levers = {name: getattr(args, name) for _, name, _, _ in SAMPLER_FLAGS}
    try:
        # Options check the levers, as for bench; built here, not in check(), as they import torch
        options = Options(samples=args.samples, seed=args.seed, checkpoints=checkpoints, steps=args.steps, **levers)
        scene = scenes_dir() / "dresser.json" if args.scene is None else find_scene(args.scene)
        live = open_live(args.rerun_connect, args.rerun_serve, args.rerun_grpc_port, args.host)
    except (ValueError, FileNotFoundError, LiveError) as e:
        print(f"gpd_viz: error: {e}", file=sys.stderr)
        return EXIT_USAGE
    if args.headless:
        from .headless import record

        code = record(scene, args.record, args.planner, options, args.problem, live)
        if args.rerun_serve is not None and code != EXIT_USAGE:  # the served viewer lives as long as this process
            print("gpd_viz: serving the run to Rerun viewers until Ctrl-C", flush=True)
            with contextlib.suppress(KeyboardInterrupt):
                threading.Event().wait()
        return code
    from .app import main

    return main(
        scene,
        host=args.host,
        port=args.port,
        scenes_dir=args.scenes_dir or scenes_dir(),
        options=options,
        planner=args.planner,
        problem=args.problem,
        live=live,
        recordings_dir=args.recordings_dir,
        records=args.records,
    )


def main(argv: list[str] | None = None) -> int:
    """The app on its own (``python app.py``): parse ``argv`` (default: the process's arguments) and run."""
    parser = argparse.ArgumentParser(description=DESCRIPTION)
    add_arguments(parser)
    return run(check(parser, parser.parse_args(argv)))
