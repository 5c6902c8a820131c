"""Streaming runs to a live Rerun viewer (``--rerun-connect``, ``--rerun-serve``), read back from a real server.

The venv's ``rerun`` CLI is the viewer's stand-in: ``rerun --serve-grpc --save F`` receives what the
app streams and writes it to ``F`` as it arrives; ``rerun URL --save F`` connects to the app's own
server (``--rerun-serve``) like a late viewer. What was received is read back with
:class:`rerun.chunk.RrdReader`, as tests/test_recording.py reads files: the same entities, data and
blueprint as the file recording of the same run. Also a viewer that is not there, one that goes
away during a run, and bad URLs and ports.
"""

from __future__ import annotations

import contextlib
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import pytest

from conftest import ROOT, SCENES
from gpd_viz.viz.recorder import FLUSH_TIMEOUT_S
from gpd_viz.viz.rerun_web import stop_group
from utils import components, free_port, steps_per_entity, wait_until

RERUN = Path(sys.executable).with_name("rerun")
DRESSER = SCENES / "dresser.json"
SHORT = ("--samples", "2", "--steps", "4")  # a run of 5 steps: seconds
WAIT_S = 240.0
STITCHED = ("**Stitched:**", "**Nothing to stitch:**", "**Stitching failed:**")  # the stitch verdicts

pytestmark = [
    pytest.mark.skipif(not RERUN.exists(), reason=f"{RERUN} is missing (rerun-sdk installs the rerun CLI)"),
    # What the CLI saves as it receives has no footer; RrdReader reads it by a scan, and says so.
    pytest.mark.filterwarnings("ignore:RRD file has no footer"),
]


def app(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "app.py"), *args], cwd=ROOT, capture_output=True, text=True, timeout=timeout
    )


def listening(port: int) -> bool:
    with socket.socket() as s:
        return s.connect_ex(("127.0.0.1", port)) == 0


@contextlib.contextmanager
def rerun_cli(args: list[str], port: int, log: Path) -> Iterator[subprocess.Popen]:
    """The ``rerun`` CLI with ``args``, once ``port`` listens; always stopped (with the viewer binary, its child)."""
    with open(log, "w") as out:
        process = subprocess.Popen([str(RERUN), *args], stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        wait_until(lambda: listening(port) or process.poll() is not None, f"rerun {args} to listen", 60)
        assert process.poll() is None, f"rerun exited with {process.returncode}: {log.read_text()}"
        yield process
    finally:
        stop_group(process)


def grpc_server(port: int, save: Path) -> contextlib.AbstractContextManager[subprocess.Popen]:
    """A Rerun gRPC server on ``port`` that writes everything it receives to ``save``."""
    return rerun_cli(["--serve-grpc", "--port", str(port), "--save", str(save)], port, save.with_suffix(".log"))


def received_one(path: Path) -> bool:
    """``path`` holds one recording with data; False while it is missing or its last frame still half written."""
    try:
        return path.exists() and len(recordings(path)) == 1
    except RuntimeError:  # "Message payload ... exceeds file size": the CLI is still writing it
        return False


def url(port: int) -> str:
    return f"rerun+http://127.0.0.1:{port}/proxy"


def recordings(path: Path) -> list:
    """The recording stores in ``path`` that hold data (a server's own store holds none)."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    return [store for store in reader.recordings() if any(True for _ in reader.stream(store=store))]


def recording_name(path: Path, store) -> str:
    return components(path, store)["/__properties"]["RecordingInfo:name"][0][0]


# ---------------------------------------------------------------------------- headless


def test_a_headless_run_streams_what_its_file_holds(tmp_path):
    """``--record F --rerun-connect URL``: the server receives the file's recording, entity by entity,
    value by value, and its blueprint."""
    from rerun.chunk import RrdReader

    port, file, received = free_port(), tmp_path / "file.rrd", tmp_path / "received.rrd"
    with grpc_server(port, received):
        result = app("--scene", str(DRESSER), "--headless", "--record", str(file), "--rerun-connect", url(port), *SHORT)
    assert result.returncode in (0, 1), result.stderr  # 1: recorded, but stitching found no path
    assert f"wrote {file}; streamed to {url(port)}" in result.stdout, result.stdout
    (store,) = recordings(received)
    assert recording_name(received, store) == "gpd on dresser, seed 0"
    sent, got = steps_per_entity(file), steps_per_entity(received)
    for entity in ("/world/diffusion/trajectories", "/costs/swept-3cm/min", "/world/plan", "/stitch/events"):
        assert entity in got, f"{entity} missing; have {sorted(got)}"
    assert got["/world/diffusion/trajectories"] == set(range(5))
    assert got == sent
    assert components(received) == components(file)
    blueprints = RrdReader(received).blueprints()
    assert len(blueprints) == 1
    assert components(received, blueprints[0]) == components(file, RrdReader(file).blueprints()[0])


def test_a_viewer_that_is_not_there_is_said_and_the_run_goes_on(tmp_path):
    port, file = free_port(), tmp_path / "file.rrd"  # nothing listens there
    result = app("--scene", str(DRESSER), "--headless", "--record", str(file), "--rerun-connect", str(port), *SHORT)
    assert result.returncode in (0, 1), result.stderr
    assert f"gpd_viz: no Rerun viewer at {url(port)} (Connection refused): this run goes on unstreamed" in result.stderr
    assert "Traceback" not in result.stderr
    assert f"wrote {file}" in result.stdout and "streamed" not in result.stdout
    assert steps_per_entity(file)["/world/diffusion/trajectories"] == set(range(5))


@pytest.mark.slow
def test_serve_hosts_the_web_viewer_and_keeps_the_run_for_a_late_viewer(tmp_path):
    """``--headless --rerun-serve``: the web viewer's page is served, and a viewer that connects after the run
    still gets all of it; Ctrl-C ends the app."""
    web, grpc, late = free_port(), free_port(), tmp_path / "late.rrd"
    out = tmp_path / "app.txt"
    with out.open("w") as log:
        process = subprocess.Popen(
            [sys.executable, str(ROOT / "app.py"), "--scene", str(DRESSER), "--headless", "--rerun-serve", str(web)]
            + ["--rerun-grpc-port", str(grpc), *SHORT],
            cwd=ROOT,
            stdout=log,
            stderr=subprocess.STDOUT,
            text=True,
            # As from a terminal: a suite started in the background by a shell without job control inherits
            # SIGINT ignored, and Python then never turns Ctrl-C into KeyboardInterrupt.
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
    try:
        wait_until(lambda: "until Ctrl-C" in out.read_text() or process.poll() is not None, "the run", WAIT_S)
        text = out.read_text()
        assert process.poll() is None, text
        page = f"http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy"
        assert f"gpd_viz: Rerun web viewer at {page}" in text, text
        with urllib.request.urlopen(page, timeout=30) as response:
            assert response.status == 200 and b"<html" in response.read().lower()
        viewer_port = free_port()  # the CLI's own server, which it starts beside the connection
        with rerun_cli(
            [url(grpc), "--save", str(late), "--port", str(viewer_port)], viewer_port, tmp_path / "late.log"
        ):
            wait_until(lambda: received_one(late), "the late viewer to receive the run", 60)
            time.sleep(2)  # the rest of the run after its first chunks
        process.send_signal(signal.SIGINT)
        assert process.wait(30) in (0, 1), out.read_text()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    (store,) = recordings(late)
    got = components(late, store)
    for entity in ("/world/diffusion/trajectories", "/costs/swept-3cm/min", "/world/plan", "/stitch/events"):
        assert entity in got, f"{entity} missing; have {sorted(got)}"


def test_bad_urls_and_taken_ports_are_usage_errors(tmp_path):
    for bad, why in (
        ("http://127.0.0.1:9876/proxy", "is not a Rerun gRPC URL"),
        ("rerun+http://127.0.0.1:9876/", "is not a Rerun gRPC URL"),
        ("rerun+http://127.0.0.1:99999/proxy", "Port out of range"),
    ):
        result = app("--rerun-connect", bad, timeout=60)
        assert result.returncode == 2 and f"--rerun-connect: '{bad}'" in result.stderr and why in result.stderr, (
            result.stderr
        )
    result = app("--headless", timeout=60)
    assert result.returncode == 2 and "--headless needs --record, --rerun-connect or --rerun-serve" in result.stderr
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        result = app("--headless", "--rerun-serve", str(free_port()), "--rerun-grpc-port", str(port), timeout=120)
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        f"gpd_viz: error: cannot listen on 127.0.0.1:{port} (Address already in use); "
        "pick another port with --rerun-grpc-port"
    ]


# ---------------------------------------------------------------------------- the app


@pytest.fixture
def served():
    """The app (in this process, with a viser server and no browser) streaming to a viewer on a free port;
    fails the test if any thread raised."""
    import viser

    from gpd_viz.planners import Options
    from gpd_viz.scene import load_scene
    from gpd_viz.viz.app import App
    from gpd_viz.viz.live import Live
    from gpd_viz.viz.scene_view import prepare

    raised = []
    previous = threading.excepthook
    threading.excepthook = lambda args: raised.append(f"{args.thread.name}: {args.exc_type.__name__}: {args.exc_value}")
    port = free_port()
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        choices = {"dresser.json": DRESSER}
        live = Live(url(port))
        app = App(
            server, choices, "dresser.json", prepare(load_scene(DRESSER)), Options(samples=2, steps=4), 64, live=live
        )
        yield app, port
        # The last draws before the server stops: viser's slider callbacks ask for them from its thread pool,
        # and a draw asked for before a command comes after it in the same pass of the loop.
        time.sleep(1)
        for _ in range(2):
            app.run_panel.loop.call(lambda: None)
        app.close()
    finally:
        server.stop()
        threading.excepthook = previous
    assert raised == [], raised


def run_to_end(app, step_only: bool = False) -> None:
    panel = app.run_panel
    panel.run(step_only)
    wait_until(lambda: panel.exact is not None, "the run and its exact verdict", WAIT_S)


@pytest.mark.slow
def test_the_app_streams_each_run_as_a_recording_of_its_own(served, tmp_path, capfd):
    """Two runs (the first stitched) reach the viewer as two recordings, each with the file's entities; a viewer
    that goes away during a run, and one that is not there, are said on stderr, and the runs go on."""
    app, port = served
    panel = app.run_panel
    received = tmp_path / "received.rrd"
    with grpc_server(port, received):
        run_to_end(app)
        panel.stitch()
        stitched = lambda: any(verdict in panel.controls.message.content for verdict in STITCHED)  # noqa: E731
        wait_until(stitched, "the stitching", WAIT_S)
        run_to_end(app)
        time.sleep(1)  # the second run's last chunks
    first, second = sorted(recordings(received), key=lambda store: "/stitch/events" not in components(received, store))
    for store in (first, second):
        got = components(received, store)
        assert recording_name(received, store) == "gpd on dresser, seed 0"
        for entity in ("/world/obstacles/0_top", "/world/robot_joints", "/world/diffusion/trajectories", "/world/plan"):
            assert entity in got, f"{entity} missing; have {sorted(got)}"
        assert len(got["/costs/colliding"]["Scalars:scalars"]) == 5  # one a step: T = 4 .. 0
    assert "/world/stitch/segments" in components(received, first)
    assert "/world/stitch/segments" not in components(received, second)

    # Nothing listens any more: the next run says so and runs.
    capfd.readouterr()
    run_to_end(app)
    assert f"gpd_viz: no Rerun viewer at {url(port)}" in capfd.readouterr().err

    # The viewer goes away in the middle of a run: a Step opens the recording, the rest is logged into the void.
    with grpc_server(port, tmp_path / "gone.rrd") as viewer:
        panel.run(step_only=True)
        wait_until(lambda: panel.history is not None and len(panel.history) == 1, "the first step", WAIT_S)
        time.sleep(0.5)
        stop_group(viewer)
    run_to_end(app)
    # The run's closing flush waits (up to FLUSH_TIMEOUT_S) on the severed connection before it tells.
    err = ""

    def told() -> bool:
        nonlocal err
        err += capfd.readouterr().err
        return f"gpd_viz: streaming to Rerun at {url(port)}: " in err and "missed part of this run" in err

    wait_until(told, "the report of the missed part", FLUSH_TIMEOUT_S + 20)
    assert len(panel.history) == 5
