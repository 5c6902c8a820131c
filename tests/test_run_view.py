"""The run view's waypoint ghost, in-process on a real viser server (no browser needed)."""

import numpy as np
import torch
import viser

from conftest import SCENES
from gpd_viz.robot import Robot
from gpd_viz.scene import load_scene
from gpd_viz.viz.run_view import RunView
from gpd_viz.viz.scene_view import prepare
from utils import free_port


def test_the_ghost_carries_the_held_box_and_drops_it_for_a_bare_scene():
    scene = load_scene(SCENES / "cubby_holding.json")
    prepared = prepare(scene)
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        view = RunView(server, prepared.urdf, scene.robot.finger_opening)
        robot = Robot(attached=scene.robot.attached)
        view.set_held(robot)
        q = np.array(scene.start) + 0.3
        view.show_ghost(q)
        (box,) = view.held
        pose = robot.held_poses(torch.tensor(q)).numpy()[0]
        assert np.allclose(box.position, pose[:3, 3], atol=1e-5)
        assert tuple(box.dimensions) == scene.robot.attached[0].box.size
        view.set_held(Robot())  # next scene holds nothing
        assert view.held == ()
        view.show_ghost(q)
    finally:
        server.stop()


def test_nodes_whose_colours_change_per_step_are_made_per_vertex():
    """viser 1.1's browser draws a segment node made with one colour in grey once the node gets per-vertex
    colours (seen in headless Chromium: a run's control polygons and paths turned grey when frames were
    quick). The run view makes such nodes with per-vertex colours from the start."""
    prepared = prepare(load_scene(SCENES / "dresser.json"))
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        view = RunView(server, prepared.urdf, prepared.scene.robot.finger_opening)
        view.new_run(guides=2)
        nodes = view.layers
        for name in ("control_polygons", "trajectories"):
            assert np.asarray(nodes[name].colors).shape[-2:] == (2, 3), name
        assert np.asarray(nodes["control_points"].colors).ndim == 2
    finally:
        server.stop()
