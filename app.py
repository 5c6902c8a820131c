"""Watch and debug GPD in the browser: ``python app.py --scene scenes/dresser.json``.

``--record OUT.rrd --headless`` plans once, writes a Rerun recording and exits.
``--rerun-connect [URL]`` / ``--rerun-serve [PORT]`` stream every run to a Rerun viewer as it runs.
"""

import argparse
import contextlib
import sys
import threading
from pathlib import Path

from gpd_viz.viz import APP_PLANNERS  # light: --help does not wait for torch and viser

ROOT = Path(__file__).resolve().parent
SCENES_DIR = ROOT / "scenes"
RERUN_URL = "rerun+http://127.0.0.1:9876/proxy"  # Rerun's own default: where `rerun` listens


def port_number(text: str) -> int:
    port = int(text)
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a port number (1-65535)")
    return port


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Serve a scene and the GPD planner's every diffusion step to a "
        "web browser (viser), or record a plan for Rerun."
    )
    parser.add_argument(
        "--scene",
        type=Path,
        default=SCENES_DIR / "dresser.json",
        help="problem to show first: a scene .json, a MoveIt requestNNNN.yaml (its sceneNNNN.yaml beside it), "
        "a robometrics .yaml or a folder of problems; for a set, the dropdown lists its problems "
        "(default: %(default)s)",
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
        "--checkpoint", type=Path, default=None, help="polynomial prior checkpoint (default: checkpoints/gpd_panda.pt)"
    )
    parser.add_argument(
        "--waypoint-checkpoint",
        type=Path,
        default=None,
        help="waypoint-space model for the waypoint planner (default: checkpoints/waypoint_panda.pt)",
    )
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to listen on (default: %(default)s, this machine only)"
    )
    parser.add_argument("--port", type=port_number, default=8080, help="port to listen on (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="sampling seed (default: %(default)s)")
    parser.add_argument("--planner", choices=APP_PLANNERS, default="gpd", help="planner (default: %(default)s)")
    parser.add_argument("--samples", type=int, default=32, help="samples per guide (default: %(default)s)")
    parser.add_argument(
        "--steps", type=int, default=None, help="diffusion steps T (default: the model's; fewer respace its schedule)"
    )
    parser.add_argument(
        "--scenes-dir",
        type=Path,
        default=SCENES_DIR,
        help="folder whose *.json files the scene dropdown lists (default: %(default)s)",
    )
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
    args = parser.parse_args(argv)
    live = args.rerun_connect is not None or args.rerun_serve is not None
    if args.record is not None and not args.headless:
        parser.error("--headless and --record go together")
    if args.headless and args.record is None and not live:
        parser.error("--headless needs --record, --rerun-connect or --rerun-serve")
    if args.rerun_connect is not None and args.rerun_serve is not None:
        parser.error("--rerun-connect and --rerun-serve: pick one")
    if args.rerun_connect is not None:
        from gpd_viz.viz.live import grpc_url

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


if __name__ == "__main__":
    args = parse_args()
    # After parsing: --help should not wait for torch and viser to import.
    from gpd_viz.planners import Options, checkpoint_paths

    checkpoints = checkpoint_paths(args.checkpoint, args.waypoint_checkpoint)
    options = Options(samples=args.samples, seed=args.seed, checkpoints=checkpoints, steps=args.steps)
    from gpd_viz.exit_codes import EXIT_USAGE
    from gpd_viz.viz.live import LiveError, open_live

    try:
        live = open_live(args.rerun_connect, args.rerun_serve, args.rerun_grpc_port, args.host)
    except LiveError as e:
        print(f"gpd_viz: error: {e}", file=sys.stderr)
        sys.exit(EXIT_USAGE)
    if args.headless:
        from gpd_viz.viz.headless import record

        code = record(args.scene, args.record, args.planner, options, args.problem, live)
        if args.rerun_serve is not None and code != EXIT_USAGE:  # the served viewer lives as long as this process
            print("gpd_viz: serving the run to Rerun viewers until Ctrl-C", flush=True)
            with contextlib.suppress(KeyboardInterrupt):
                threading.Event().wait()
        sys.exit(code)
    from gpd_viz.viz.app import main

    sys.exit(
        main(
            args.scene,
            host=args.host,
            port=args.port,
            scenes_dir=args.scenes_dir,
            options=options,
            planner=args.planner,
            problem=args.problem,
            live=live,
            recordings_dir=args.recordings_dir,
            records=args.records,
        )
    )
