"""What the app shows is what the planner has: the goal ghost at the planner's goal, and the stitch message
(the same with real Chromium tabs driving the app: ``tests/browser/test_state_page.py``).
"""

from __future__ import annotations

import contextlib
import json
import threading

import numpy as np
import pytest
import viser

from conftest import SCENES
from gpd_viz.planners import Context, Options
from gpd_viz.robot import scene_robot
from gpd_viz.scene import load_scene
from gpd_viz.stitching import Segment, StitchResult
from gpd_viz.viz import run_panel
from gpd_viz.viz.app import App, scene_choices
from gpd_viz.viz.history import RunHistory
from gpd_viz.viz.scene_view import SceneView, prepare
from utils import free_port, shown_joints, wait_until, xarm6_scene


def test_the_goal_ghost_stands_at_the_planners_goal():
    """A pose goal: the ghost is the goal the planner plans to, solved once, with the exact checker.
    (The ghost's own sphere-checked IK stood 0.47 rad away from it on this scene.)"""
    scene = load_scene(SCENES / "tabletop.json")
    prepared = prepare(scene)
    with Context.build(scene) as planner:  # as the planners and the benchmark build it
        goal = planner.goal
    np.testing.assert_allclose(prepared.goal_joints, goal, atol=1e-9)
    np.testing.assert_allclose(prepared.context.goal, goal, atol=1e-9)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        view = SceneView(server)
        view.show(prepared)
        np.testing.assert_allclose(shown_joints(view.goal_robot), goal, atol=1e-5)
        np.testing.assert_allclose(shown_joints(view.robot), scene.start, atol=1e-5)
    finally:
        server.stop()
        prepared.context.close()


def test_stitch_verdict_says_what_was_stitched():
    run = RunHistory("gpd", (), samples=4, seed=0, context=None)
    path = np.zeros((50, 7))
    kept = StitchResult(True, [Segment("candidate", path, candidate=13, first=0, last=49)], time_s=0.01)
    assert run_panel.stitch_verdict(kept, run, first_final=12) == (
        "**Nothing to stitch:** the best final sample (guide 1 sample 1) is collision-free under pybullet, kept as "
        "it is (50 waypoints, 0.0 s)"
    )
    stitched = StitchResult(
        True,
        [
            Segment("candidate", path[:10], candidate=13, first=0, last=9),
            Segment("stitch", path[:5]),
            Segment("candidate", path[:41], candidate=2, first=9, last=49),
        ],
        time_s=1.25,
    )
    assert run_panel.stitch_verdict(stitched, run, 12) == (
        "**Stitched:** 3 segments (1 RRT-Connect stitch), 54 waypoints (1.2 s)"
    )
    failed = StitchResult(False, failure="no stitch from candidate 3 at waypoint 7 (4 attempts)", time_s=0.5)
    assert run_panel.stitch_verdict(failed, run, 12) == (
        "**Stitching failed:** no stitch from candidate 3 at waypoint 7 (4 attempts) (0.5 s)"
    )


def test_a_scene_of_another_robot_is_refused_and_the_one_on_show_stays(tmp_path):
    """The page's robots are built once per server: a scene for the xArm6 is not shown over the Panda's."""
    path = SCENES / "dresser.json"
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = App(server, {path.name: path}, path.name, prepare(load_scene(path)), Options(samples=2), 64)
        other = xarm6_scene(tmp_path)
        assert not app.open(lambda: load_scene(other), other.name)
        assert app.prepared.scene.name == "dresser"
        wait_until(lambda: "Still showing **dresser**" in app.status, "the refusal")
        assert "robot.urdf: its robot xarm6_robot.urdf is not the one on show (panda.urdf)" in app.status
    finally:
        server.stop()


def test_the_scene_dropdown_lists_the_scenes_for_the_robot_on_show(tmp_path):
    """Started on the iiwa's scene, the dropdown leaves out the Panda's (which it would refuse); a file that does
    not read stays listed, so that picking it says what is wrong."""
    (tmp_path / "broken.json").write_text("{")
    for name in ("dresser.json", "iiwa_dresser.json"):
        data = json.loads((SCENES / name).read_text())
        if "card" in data["robot"]:  # named from the scenes folder
            data["robot"]["card"] = str((SCENES / data["robot"]["card"]).resolve())
        (tmp_path / name).write_text(json.dumps(data))
    shown = {name: scene_robot(load_scene(tmp_path / name)).urdf for name in ("dresser.json", "iiwa_dresser.json")}
    iiwa, label = scene_choices(tmp_path, tmp_path / "iiwa_dresser.json", shown["iiwa_dresser.json"])
    assert (sorted(iiwa), label) == (["broken.json", "iiwa_dresser.json"], "iiwa_dresser.json")
    panda, label = scene_choices(tmp_path, tmp_path / "dresser.json", shown["dresser.json"])
    assert (sorted(panda), label) == (["broken.json", "dresser.json"], "dresser.json")


@contextlib.contextmanager
def dresser_panel():
    """The run panel of the dresser's app, with gpd x 32 runs."""
    path = SCENES / "dresser.json"
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    app = App(server, {path.name: path}, path.name, prepare(load_scene(path)), Options(samples=32), 64)
    try:
        yield app.run_panel
    finally:
        app.close()
        server.stop()


def press_during_check(panel, press, tries: int = 3) -> tuple[int, object]:
    """Start runs until ``press`` gets onto the loop while pybullet checks the run's final samples; returns that
    run's number and what ``press`` returned.

    A busy loop may take a run's end and its verdict in one go (a draw can outlast the check), leaving no moment
    to press in; the next run then gets its chance.
    """
    for _ in range(tries):
        panel.run(step_only=False)
        number = panel.history.number

        def ended(number: int = number) -> bool:
            return "check of the final samples is running" in panel.controls.message.content or (
                panel.history.number == number and panel.exact is not None
            )

        wait_until(ended, f"run {number}'s end")
        pressed = panel.loop.call(lambda: None if panel.exact is not None else (press(),))
        if pressed is not None:
            return number, pressed[0]
    pytest.fail(f"pybullet's check of each of {tries} runs was over before the loop could take a press")


def test_a_run_is_done_before_pybullets_check_and_a_stitch_pressed_meanwhile_waits_for_it():
    """The run's message comes as the planner ends, saying pybullet's check is running; Stitch pressed during
    the check starts once the verdict is in, instead of being refused."""
    with dresser_panel() as panel:

        def press_stitch() -> str:
            panel._stitch()
            return panel.controls.message.content

        _, said = press_during_check(panel, press_stitch)
        assert said == "**Stitch** starts once pybullet's check of the final samples is done."
        wait_until(lambda: panel.exact is not None, "pybullet's verdict")
        wait_until(
            lambda: any(word in panel.controls.message.content for word in ("Stitched", "Nothing to stitch", "failed")),
            "the stitching that waited for the verdict",
        )
        assert "**Stitching failed:**" not in panel.controls.message.content  # an error, not a verdict


def test_a_run_replaced_before_its_verdict_is_still_kept_for_comparison():
    """Run pressed again while pybullet checks the last run: that run is kept, with its own options."""
    with dresser_panel() as panel:

        def run_again() -> None:
            panel.controls.seed.value = 1
            panel._run(step_only=False)

        replaced, _ = press_during_check(panel, run_again)
        wait_until(lambda: panel.history.number == replaced + 1 and panel.exact is not None, "the new run's verdict")
        kept = tuple(f"run {n}: gpd, seed 0, 32 samples, scale 1, T 64" for n in range(replaced, 0, -1))
        assert panel.controls.compare.options[1:] == kept  # with any runs that gave no moment to press in


def test_closing_the_app_waits_for_its_background_work():
    """Closed right after a run's verdict (the app's Ctrl-C), while frames are still made behind the run, the
    app returns once its worker and frame threads are done: a process that ends while they compute in torch
    is aborted at its exit."""
    with dresser_panel() as panel:
        panel.run(step_only=False)
        wait_until(lambda: panel.exact is not None, "the run's verdict")
        panel.close()
        assert [t.name for t in threading.enumerate() if t.name in ("gpd-worker", "gpd-frames")] == []
