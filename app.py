"""Watch a gpd_viz scene in the browser: ``python app.py --scene scenes/dresser.json``."""

import argparse
import sys
from pathlib import Path

SCENES_DIR = Path(__file__).resolve().parent / "scenes"


def port_number(text: str) -> int:
    port = int(text)
    if not 1 <= port <= 65535:
        raise argparse.ArgumentTypeError(f"{port} is not a port number (1-65535)")
    return port


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description="Serve a scene (obstacles, start, goal) to a web browser with viser.")
    parser.add_argument("--scene", type=Path, default=SCENES_DIR / "dresser.json",
                        help="scene JSON file to show first (default: %(default)s)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default: %(default)s, this machine only)")
    parser.add_argument("--port", type=port_number, default=8080, help="port to listen on (default: %(default)s)")
    parser.add_argument("--scenes-dir", type=Path, default=SCENES_DIR,
                        help="folder whose *.json files the scene dropdown lists (default: %(default)s)")
    return parser.parse_args(argv)


if __name__ == "__main__":
    args = parse_args()
    from gpd_viz.viz.app import main  # after parsing: --help should not wait for torch and viser to import

    sys.exit(main(args.scene, host=args.host, port=args.port, scenes_dir=args.scenes_dir))
