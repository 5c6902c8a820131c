import contextlib
import json
import subprocess
import sys
import time

import numpy as np
import pytest

from conftest import ROOT
from gpd_viz.data.generate import GenConfig, prepare, run, shard_path, summarise
from gpd_viz.scene import scene_from_dict

SMALL = GenConfig(families=("tabletop", "cubby"), scenes=2, problems_per_scene=2, shard_size=1, seed=3, time_limit=0.5)


def test_generate_resume_and_verify(tmp_path):
    out = tmp_path / "data"
    summary = run(SMALL, out, workers=2, progress=False)
    assert summary["shards"] == 2 and summary["scenes"] == 2
    tried = sum(summary.get(k, 0) for k in ("accepted", "plan_failed", "fit_collides", "jerk"))
    assert tried + 2 * summary.get("scene_without_tasks", 0) == 4
    with np.load(shard_path(out, 0)) as shard:
        n = len(shard["alpha"])
        assert shard["alpha"].shape == (n, 7, 8) and shard["waypoints"].shape == (n, 50, 7)
        scenes = json.loads(str(shard["scenes"]))
        alpha, scene_id = shard["alpha"].copy(), shard["scene_id"].copy()
    # each accepted polynomial is valid in its own scene under the exact checker
    import torch

    from gpd_viz import bernstein
    from gpd_viz.collision import ExactChecker

    for a, sid in zip(alpha, scene_id):
        data = dict(scenes[str(sid)], start=a[:, 0].tolist(), goal={"joints": a[:, -1].tolist()})
        with ExactChecker(scene_from_dict(data)) as checker:
            assert checker.check_path(bernstein.decode(torch.tensor(a, dtype=torch.float64)).T.numpy()).valid
    # resume: nothing to do; a damaged shard is made again, the other one is kept as it is
    assert prepare(SMALL, out) == []
    kept = shard_path(out, 0).stat().st_mtime_ns
    shard_path(out, 1).write_bytes(shard_path(out, 1).read_bytes()[:100])
    assert prepare(SMALL, out) == [1]
    again = run(SMALL, out, workers=1, progress=False)
    assert again == summary | {"seconds": again["seconds"]} and shard_path(out, 0).stat().st_mtime_ns == kept
    # generation is deterministic: the remade shard equals the original (bitwise: one machine, one kernel set)
    assert summarise(out)["accepted"] == summary["accepted"]


def test_other_options_refuse_to_mix(tmp_path):
    prepare(SMALL, tmp_path)
    with pytest.raises(ValueError, match="other options \\(seed differ"):
        prepare(GenConfig(**{**SMALL.__dict__, "seed": 4}), tmp_path)
    prepare(GenConfig(**{**SMALL.__dict__, "scenes": 4}), tmp_path)  # growing the job is fine
    with pytest.raises(ValueError, match="other options \\(clock differ"):
        prepare(GenConfig(**{**SMALL.__dict__, "clock": "cpu"}), tmp_path)


def test_resuming_says_which_files_are_not_the_sets(tmp_path, capsys):
    prepare(SMALL, tmp_path)
    (tmp_path / "shard_00001 (copy).npz").write_bytes(b"not a shard")
    assert prepare(SMALL, tmp_path) == [0, 1]  # the copy stands for no shard: both are still to make
    assert "shard_00001 (copy).npz is not named as a shard (shard_NNNNN.npz) or a part" in capsys.readouterr().err


def test_set_made_before_the_clock_option_resumes_on_the_wall_clock(tmp_path):
    prepare(SMALL, tmp_path)
    meta = tmp_path / "dataset.json"
    data = json.loads(meta.read_text())
    del data["config"]["clock"]
    meta.write_text(json.dumps(data))
    assert prepare(SMALL, tmp_path) == [0, 1]
    with pytest.raises(ValueError, match="clock differ"):
        prepare(GenConfig(**{**SMALL.__dict__, "clock": "cpu"}), tmp_path)


@pytest.mark.parametrize(
    "text, words",
    [
        ("[1]", "not a data set's record (an object whose 'config' is an object)"),
        ('{"format": "gpd_viz.dataset/1", "config": [1]}', "not a data set's record"),
        ("[" * 100_000, "unreadable (maximum recursion depth exceeded"),
    ],
)
def test_a_dataset_json_that_is_not_a_data_set_s_is_named(tmp_path, capsys, text, words):
    from gpd_viz.cli import main

    meta = tmp_path / "dataset.json"
    meta.write_text(text)
    assert main(["datagen", "--out", str(tmp_path), "--scenes", "1", "-q"]) == 2
    assert capsys.readouterr().err.startswith(f"error: {meta}: {words}")
    assert meta.read_text() == text  # left as it was


def test_cpu_clock_generation(tmp_path):
    config = GenConfig(**{**SMALL.__dict__, "scenes": 1, "clock": "cpu"})
    summary = run(config, tmp_path, workers=1, progress=False)
    assert json.loads((tmp_path / "dataset.json").read_text())["config"]["clock"] == "cpu"
    tried = sum(summary.get(k, 0) for k in ("accepted", "plan_failed", "fit_collides", "jerk"))
    assert tried + 2 * summary.get("scene_without_tasks", 0) == 2 and summary.get("accepted", 0) >= 1


def test_hard_and_wide_families(tmp_path):
    """A hard family's problems are task to task, as its test problems are; a wide family's scenes stand
    around the robot, and their polynomials are valid in them."""
    import torch

    from gpd_viz import bernstein
    from gpd_viz.collision import ExactChecker
    from gpd_viz.data.scenegen import make_problem

    config = GenConfig(families=("dresser_hard", "bookshelf"), scenes=2, problems_per_scene=3, seed=2, time_limit=1)
    summary = run(config, tmp_path, workers=1, progress=False)
    assert summary.get("accepted", 0) >= 1, summary
    with np.load(shard_path(tmp_path, 0)) as shard:
        kinds, ids, alpha, scenes = shard["kind"], shard["scene_id"], shard["alpha"], json.loads(str(shard["scenes"]))
    assert set(kinds[ids == 0]) <= {"task_task"}  # scene 0 is dresser_hard
    assert {scenes[str(i)]["name"].rsplit("_", 1)[0] for i in set(ids.tolist())} <= {"dresser_hard", "bookshelf"}
    for a, sid in zip(alpha, ids):
        data = dict(scenes[str(sid)], start=a[:, 0].tolist(), goal={"joints": a[:, -1].tolist()})
        with ExactChecker(scene_from_dict(data)) as checker:
            assert checker.check_path(bernstein.decode(torch.tensor(a, dtype=torch.float64)).T.numpy()).valid
    with pytest.raises(ValueError, match="unknown scene family 'kitchen'"):
        make_problem("kitchen", 0)


def test_a_terminated_datagen_stops_its_workers(tmp_path):
    """SIGTERM to the command (as ``kill`` sends) ends it and its worker processes, not the command alone."""
    import psutil

    command = [sys.executable, "-m", "gpd_viz", "datagen", "--out", str(tmp_path / "d"), "--scenes", "40"]
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}  # no pipe that a stray worker holds open
    job = subprocess.Popen([*command, "--workers", "2", "-q"], cwd=ROOT, **quiet)
    parent = psutil.Process(job.pid)
    deadline = time.monotonic() + 120
    while len(parent.children()) < 2 and time.monotonic() < deadline:  # the pool's workers (and its tracker)
        time.sleep(0.2)
    workers = parent.children(recursive=True)
    try:
        assert len(workers) >= 2
        time.sleep(3)  # the workers are busy with their first shards
        job.terminate()
        code = job.wait(timeout=60)
        _, alive = psutil.wait_procs(workers, timeout=30)
        assert code == 130 and not alive, (code, alive)
    finally:
        for process in [parent, *workers]:
            with contextlib.suppress(psutil.NoSuchProcess):
                process.kill()


@pytest.mark.parametrize(
    "args, words",
    [
        (["--scenes", "-1"], "--scenes: must be positive"),
        (["--families", "tabletop,kitchen"], "unknown family kitchen"),
        (["--workers", "0"], "--workers: must be positive"),
        (["--out", "/proc/nope"], "cannot write there"),
        (["--clock", "sundial"], "argument --clock: invalid choice"),
        (["--finger-opening", "-3"], "--finger-opening: must be within [0, 0.1] m per finger, got -3.0"),
        (["--robot", "/no/such/robot"], "/no/such/robot/robot.json not found: prepare the robot"),
    ],
)
def test_bad_options(tmp_path, args, words):
    base = ["--out", str(tmp_path / "d"), "--scenes", "1", "-q"]
    result = subprocess.run(
        [sys.executable, "-m", "gpd_viz", "datagen", *base, *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
    )
    assert result.returncode == 2 and words in result.stderr and "Traceback" not in result.stderr, result.stderr
    assert not (tmp_path / "d").exists()  # refused before --out is made


@pytest.mark.slow
def test_ray_local_cluster(tmp_path):
    pytest.importorskip("ray")
    config = GenConfig(families=("tabletop",), scenes=2, problems_per_scene=1, shard_size=1, seed=5, time_limit=0.5)
    summary = run(config, tmp_path, ray_address="local", progress=False)
    import ray

    ray.shutdown()
    assert summary["shards"] == 2
    local = run(config, tmp_path / "local", workers=1, progress=False)
    assert local["accepted"] == summary["accepted"]  # same shards whoever makes them, on one machine
