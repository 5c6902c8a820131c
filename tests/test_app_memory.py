"""What a run leaves behind once it is no longer kept: nothing.

The app keeps the last KEPT_RUNS finished runs, which *Compare with* offers, and no more. Before these checks
it kept every run until Python's cyclic collector made a rare full pass (the worker and its callbacks formed a
cycle), and each drawing frame's arrays held the transforms of every link of every configuration of its step
(a view of them). ``benchmarks/bench_app_memory.py`` gives the resident memory over 120 runs in a real browser.
"""

from __future__ import annotations

import gc
import time
import weakref

import numpy as np
import psutil
import pytest
import torch
import viser

from conftest import SCENES
from gpd_viz.costs import PRESETS
from gpd_viz.planners import PLANNERS, Context, Options, diffusion_steps
from gpd_viz.scene import load_scene
from gpd_viz.viz.app import App
from gpd_viz.viz.compare import KEPT_RUNS
from gpd_viz.viz.history import frame_from_step
from gpd_viz.viz.memory import _malloc_trim, give_back_freed_memory
from gpd_viz.viz.runner import Worker
from gpd_viz.viz.scene_view import prepare
from utils import free_port, wait_until


def _owner(array: np.ndarray) -> np.ndarray | object:
    """The array (or foreign object) that owns the memory under ``array``."""
    while isinstance(array.base, np.ndarray):
        array = array.base
    return array if array.base is None else array.base


def test_a_frames_arrays_hold_only_their_own_data():
    scene = load_scene(SCENES / "dresser.json")
    with Context.build(scene) as context:
        planner = PLANNERS["gpd"]
        step = next(diffusion_steps(planner, context, Options(samples=4), PRESETS[planner.preset]))
        frame = frame_from_step(context, step)
    g, n, length, horizon = *step.x.shape[:2], step.x.shape[-1], step.q.shape[2]
    arrows = frame.arrow_to.shape[2]
    for name in ("control", "paths", "arrow_from", "arrow_to"):
        owner = _owner(getattr(frame, name))
        assert isinstance(owner, np.ndarray), f"{name}'s memory belongs to a {type(owner).__name__}"
        # the hand positions of one FK call (control points, waypoints, moved waypoints), or a copy of part of it
        assert owner.nbytes <= g * n * (length + horizon + arrows) * 3 * owner.itemsize, name


def test_a_finished_worker_lets_go_of_its_callbacks():
    """A run's callback closes over its worker (Run after Steps calls run_free); the worker must not keep it."""
    kept = []

    class Run:  # stands for what a run's callbacks hold: its history
        pass

    def start() -> weakref.ref:
        run = Run()
        worker = Worker(lambda: iter(range(3)), lambda record: (run, worker.run_free()), lambda _: None, kept.append)
        worker.start().join(10)
        assert not worker.alive
        return weakref.ref(run)

    gc.disable()  # only reference counting may free it
    try:
        assert start()() is None
    finally:
        gc.enable()
    assert kept == []


def test_a_run_is_freed_once_it_leaves_the_kept_runs():
    """The app keeps the last KEPT_RUNS finished runs for *Compare with*; one run later, with no cyclic
    collection between, the oldest run's history and steps are gone."""
    path = SCENES / "dresser.json"
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        app = App(server, {path.name: path}, path.name, prepare(load_scene(path)), Options(samples=2), 64)
        panel = app.run_panel

        def run() -> None:
            panel.run(step_only=False)
            wait_until(lambda: panel.history is not None and panel.history.finished, "the run to finish")
            wait_until(lambda: panel.exact is not None, "pybullet's verdict")
            time.sleep(0.2)  # the draw loop's last frame of the run

        run()
        gc.disable()
        try:
            history, step = weakref.ref(panel.history), weakref.ref(panel.history.steps[-1])
            tensor = panel.history.steps[-1].q
            probe = weakref.ref(tensor)
            del tensor
            for _ in range(KEPT_RUNS - 1):
                run()
            assert history() is not None  # still offered for comparison
            run()
            assert history() is None and step() is None and probe() is None
        finally:
            gc.enable()
    finally:
        server.stop()
    assert torch.is_tensor(panel.history.steps[-1].q)
    app.close()


@pytest.mark.skipif(_malloc_trim() is None, reason="the C library is not glibc")
def test_freed_memory_goes_back_to_the_system():
    """Memory freed in the middle of the C heap stays resident until it is handed back."""
    rss = lambda: psutil.Process().memory_info().rss  # noqa: E731
    blocks = [np.ones(512) for _ in range(60_000)]  # 4 kB each, from the heap: about 240 MB
    above = np.ones(512)  # allocated after them, so the heap cannot shrink from its top
    del blocks
    before = rss()
    give_back_freed_memory()
    assert before - rss() > 100 * 2**20
    assert above.sum() == 512
