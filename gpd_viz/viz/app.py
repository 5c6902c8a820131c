"""The viser server: the scene view, a panel to pick a scene and read about it, the run panel, start-up checks.

Start-up problems (bad scene file, bad checkpoint, port taken) end the program with one
line on stderr and exit status 2. Once serving, a bad scene picked in the panel is
reported there and the previous scene stays on screen; a scene that cannot be planned
(invalid start, unreachable goal) is shown with the reason, in the panel and on stderr.

Scene and GUI updates, here too, are commands for the run panel's draw loop
(:class:`~gpd_viz.viz.draw_loop.DrawLoop`): a scene switch takes its place between the
loop's other work, never in the middle of a redraw or of **Play**'s animation.
"""

from __future__ import annotations

import dataclasses
import errno
import os
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
import viser

from ..costs import warm_up
from ..exit_codes import EXIT_USAGE
from ..importers import Selection, open_problem, problem_labels
from ..planners import APP_PLANNERS, Options, load_model
from ..robot import panda_urdf_path
from ..scene import JointGoal, RobotSetup, Scene, SceneError, load_scene
from .failures import read_failures
from .failures_panel import FailuresPanel
from .live import Live
from .ports import listen_error
from .run_panel import RunPanel
from .saving import is_loopback
from .scene_view import PreparedScene, SceneView, frame_camera, prepare

CHECKOUT = Path(__file__).resolve().parents[2]  # where a benchmark's relative problem paths also resolve


class StartupError(Exception):
    """A reason the server cannot start, phrased for the user."""


def _robot_urdf(path: Path) -> Path | None:
    """The URDF of the scene in ``path``, resolved; None if the file does not read as a scene."""
    try:
        urdf = load_scene(path).robot.urdf
    except (OSError, ValueError):
        return None
    return Path(urdf).resolve() if urdf is not None else panda_urdf_path().resolve()


def scene_choices(scenes_dir: Path, first: Path, urdf: Path) -> tuple[dict[str, Path], str]:
    """Dropdown labels to files (``scenes_dir/*.json`` by file name, and ``first``), and ``first``'s label.

    Scenes for another robot than ``urdf`` (``first``'s) are left out: the page's robots are built once. Files
    that do not read stay, so that picking one shows what is wrong with it."""
    robot = urdf.resolve()
    files = sorted(scenes_dir.glob("*.json"))
    choices = {p.name: p for p in files if _robot_urdf(p) in (robot, None)}
    for label, path in choices.items():
        if path.resolve() == first.resolve():
            return choices, label
    return {str(first): first, **choices}, str(first)


def _same_robot(new: PreparedScene, shown: PreparedScene) -> None:
    """SceneError (after closing ``new``) if ``new`` is for another robot: the page's robots are built once."""
    if new.robot.urdf.resolve() == shown.robot.urdf.resolve():
        return
    if new.context is not None:
        new.context.close()
    raise SceneError(
        new.scene.source,
        "robot.urdf",
        f"its robot {new.robot.urdf.name} is not the one on show ({shown.robot.urdf.name}); "
        "start the app on this scene for its robot",
    )


def set_choices(selection: Selection) -> tuple[dict[str, Scene], str]:
    """Dropdown labels to the problems of an open set, and the label of the selected one."""
    labels = problem_labels(selection.problems)
    return {label: p.scene for label, p in zip(labels, selection.problems)}, labels[selection.index]


def check_port_free(host: str, port: int) -> None:
    """Raise StartupError if nothing can listen on host:port.

    viser silently moves to the next free port instead, which would leave the printed
    URL (and any bookmark) pointing at whatever already holds the port.
    """
    error = listen_error(host, port)
    if error is None:
        return
    if error.errno == errno.EADDRINUSE:
        raise _port_in_use(host, port)
    raise StartupError(f"cannot listen on {host}:{port}: {error.strerror or error}")


def _port_in_use(host: str, port: int) -> StartupError:
    return StartupError(f"port {port} on {host} is already in use; pick another with --port")


def _format_joints(joints) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in joints) + ")"


def status_markdown(prepared: PreparedScene, label: str) -> str:
    scene = prepared.scene
    kinds = Counter(type(obstacle).__name__.lower() for obstacle in scene.obstacles)
    breakdown = ", ".join(f"{kind}: {n}" for kind, n in kinds.items())
    lines = [
        f"**Scene:** {scene.name} (`{label}`)",
        f"**Obstacles:** {len(scene.obstacles)}" + (f" ({breakdown})" if breakdown else ""),
        f"**Start:** {_format_joints(scene.start)}",
    ]
    if isinstance(scene.goal, JointGoal):
        lines.append(f"**Goal:** joints {_format_joints(scene.goal.joints)} (green ghost)")
    else:
        position = ", ".join(f"{v:.3f}" for v in scene.goal.position)
        lines.append(f"**Goal:** `{scene.goal.link or prepared.robot.tool_link}` at ({position}) (axes)")
        if prepared.goal_joints is not None:
            lines.append(f"**Goal IK:** {_format_joints(prepared.goal_joints)} (green ghost)")
        else:
            lines.append(f"**Goal IK:** none found: {prepared.goal_problem}")
    # Two trailing spaces: a markdown line break, so each field gets its own line.
    return "  \n".join(lines)


def error_markdown(error: SceneError, label: str, showing: Scene) -> str:
    return f"**Could not load `{label}`**  \n`{error}`  \n\nStill showing **{showing.name}**."


class App:
    """The GUI panel and the drawn scene of one server."""

    def __init__(
        self,
        server: viser.ViserServer,
        choices: dict[str, Path | Scene],  # scene files, read when picked, or the problems of a set
        label: str,
        prepared: PreparedScene,
        options: Options = Options(),
        steps: int = 64,
        planner: str = "gpd",
        live: Live | None = None,
        recordings_dir: Path = Path("recordings"),
    ):
        self._server = server
        self._choices = choices
        self._device, self._seed = options.device, options.seed
        self._lock = threading.Lock()  # select() runs on viser's thread pool: one scene loading at a time
        self._view = SceneView(server)
        # Per client: the canvas size and camera position it was last framed with.
        self._framed: dict[int, tuple[tuple[int, int], np.ndarray]] = {}
        server.scene.set_up_direction("+z")
        # Cascaded shadow maps draw the scene three more times a frame, which a browser without a GPU
        # pays for on the CPU.
        server.scene.configure_default_lights(cast_shadow=False)
        # Beside the canvas, not floating over it, so the framed scene is all in view.
        server.gui.main_panel.dock_right()
        self._dropdown = server.gui.add_dropdown("Scene", tuple(choices), initial_value=label)
        self._status = server.gui.add_markdown("")
        self._show(prepared, label)
        self.run_panel = RunPanel(server, self._view, prepared, options, steps, planner, live, recordings_dir)
        self._loop = self.run_panel.loop
        self._loop.call(lambda: self._add_problem(label))
        self._dropdown.on_update(lambda event: self.select(event.target.value))
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(lambda client: self._loop.post(lambda: self._framed.pop(client.client_id, None)))

    @property
    def prepared(self) -> PreparedScene:
        """The scene on show."""
        return self._prepared

    @property
    def status(self) -> str:
        """The scene panel's text: what is on show, or why a scene could not be."""
        return self._status.content

    @property
    def scene_dropdown(self) -> viser.GuiDropdownHandle:
        return self._dropdown

    @property
    def scene_view(self) -> SceneView:
        return self._view

    def close(self) -> None:
        """Stop what the app computes in the background (:meth:`RunPanel.close`) before the process ends."""
        self.run_panel.close()

    def select(self, label: str) -> None:
        """Show the scene behind a dropdown label, or the reason it cannot be shown; returns once shown."""
        choice = self._choices[label]
        self.open(lambda: choice if isinstance(choice, Scene) else load_scene(choice), label)

    def open(self, read: Callable[[], Scene], label: str) -> bool:
        """Show the scene ``read`` gives (it may raise SceneError), or the reason it cannot be shown; returns
        once shown, whether it was."""
        with self._lock:
            # The problem's context (pybullet, IK for a pose goal) takes a moment: built here, off the loop.
            self._loop.post(lambda: setattr(self._status, "content", f"Loading `{label}`..."))
            try:
                prepared = prepare(read(), self._device, self._seed)
                _same_robot(prepared, self._prepared)
            except SceneError as e:
                text = error_markdown(e, label, self._prepared.scene)
                self._loop.call(lambda: setattr(self._status, "content", text))
                return False
            self._loop.call(lambda: self._switch(prepared, label))
            return True

    def _switch(self, prepared: PreparedScene, label: str) -> None:
        self.run_panel.set_scene(prepared)  # first: stops Play and the run, which hold the old scene's nodes
        self._show(prepared, label)
        self._add_problem(label)
        for client in self._server.get_clients().values():
            self._frame(client)

    def _add_problem(self, label: str) -> None:
        problem = self.run_panel.problem
        if problem is not None:
            self._status.content = f"{status_markdown(self._prepared, label)}  \n**Cannot plan:** {problem}"

    def _show(self, prepared: PreparedScene, label: str) -> None:
        self._prepared = prepared
        self._view.show(prepared)
        self._status.content = status_markdown(prepared, label)

    def _on_connect(self, client: viser.ClientHandle) -> None:
        # viser's default camera sits far away and shows the Panda tiny.
        self._loop.post(lambda: self._frame(client))
        # The newest camera state of a client is all that counts.
        client.camera.on_update(
            lambda camera: self._loop.post(lambda: self._reframe(camera), key=("camera", client.client_id))
        )

    def _reframe(self, camera: viser.CameraHandle) -> None:
        # A tab reports its canvas before the docked panel takes its share, and windows get
        # resized: frame again for the new size, unless the user has moved the camera since.
        framed = self._framed.get(camera.client.client_id)
        if framed is None:  # disconnected meanwhile
            return
        size, position = framed
        resized = (camera.image_width, camera.image_height) != size
        untouched = np.allclose(camera.position, position, atol=1e-3)
        if resized and untouched:
            self._frame(camera.client)

    def _frame(self, client: viser.ClientHandle) -> None:
        frame_camera(client.camera, self._prepared)
        self._framed[client.client_id] = (
            (client.camera.image_width, client.camera.image_height),
            client.camera.position.copy(),
        )


def model_steps(options: Options, robot: RobotSetup | None = None) -> int:
    """The polynomial model's T (the one for ``robot``); raises StartupError for a missing or wrong checkpoint."""
    try:
        return load_model("polynomial", options, robot).net.config.T
    except (OSError, ValueError, KeyError, RuntimeError) as e:  # torch.load raises any of these for a bad file
        raise StartupError(f"checkpoint: {e}") from None


def main(
    scene_path: Path,
    host: str = "127.0.0.1",
    port: int = 8080,
    scenes_dir: Path = Path("scenes"),
    options: Options = Options(),
    planner: str = "gpd",
    problem: str | None = None,
    live: Live | None = None,
    recordings_dir: Path = Path("recordings"),
    records: Path | None = None,
) -> int:
    """Serve the problem (``problem`` of a set: :func:`~gpd_viz.importers.open_problem`) until interrupted,
    streaming every run to ``live`` if given; returns the exit status. With ``records`` (``bench --json``
    output) the *Failures* folder lists its failures, and the app starts on the first one."""
    try:
        failures = None
        if records is not None:
            failures = read_failures(records, CHECKOUT)
            for note in failures.notes:
                print(f"gpd_viz: {records}: {note}", file=sys.stderr)
            if failures.entries:
                first = failures.entries[0]
                scene_path, problem = first.scene, first.key
                planner = first.app_planner if first.app_planner in APP_PLANNERS else planner
                options = dataclasses.replace(
                    options,
                    seed=first.seed,
                    samples=first.samples,
                    steps=first.steps,
                    late_updates=first.late_updates,
                    refine_steps=first.refine_steps,
                )
        selection = open_problem(scene_path, problem)
        prepared = prepare(selection.problem.scene, options.device, options.seed)
        check_port_free(host, port)
        steps = model_steps(options, prepared.scene.robot)
    except (SceneError, StartupError, ValueError) as e:
        return _fail(e)
    if "OMP_NUM_THREADS" not in os.environ:
        # The browser showing the run mostly renders on the same cores, where torch's threads
        # would wait on each other (docs/app_performance.md has the measurements).
        torch.set_num_threads(1)
    server = viser.ViserServer(host=host, port=port, label="gpd_viz")
    if server.get_port() != port:  # someone took the port between the check and viser binding it
        server.stop()
        return _fail(_port_in_use(host, port))
    threading.Thread(target=warm_up, name="compile-costs", daemon=True).start()
    if scene_path.suffix == ".json":
        choices, label = scene_choices(scenes_dir, scene_path, prepared.robot.urdf)
    else:
        choices, label = set_choices(selection)
        for error in selection.skipped:
            print(f"gpd_viz: left out of the dropdown: {error}", file=sys.stderr)
    app = App(server, choices, label, prepared, options, steps, planner, live, recordings_dir)
    if failures is not None:
        panel = app.run_panel
        order = app.scene_dropdown.order + 0.5  # below the scene's dropdown, above the run
        FailuresPanel(server, failures, str(records), app.open, panel.controls, panel.loop, order)
    if not is_loopback(host):
        print(
            f"gpd_viz: warning: listening on {host}: anyone who can reach port {port} can run plans and save "
            f"recordings into {recordings_dir}/",
            file=sys.stderr,
            flush=True,
        )
    print(f"gpd_viz: showing {prepared.scene.name} at http://{host}:{port}", flush=True)
    try:
        while True:
            time.sleep(3600)  # viser serves from its own threads
    except KeyboardInterrupt:
        pass
    finally:
        app.close()
        server.stop()
    return 0


def _fail(error: Exception) -> int:
    print(f"gpd_viz: error: {error}", file=sys.stderr)
    return EXIT_USAGE
