"""A 6-joint arm, the xArm6 of pybullet_data, through the whole pipeline at a tiny scale: its spheres fitted,
a few expert trajectories generated, a prior trained on them, and a headless run recorded with that prior.
Nothing on the way may assume the Panda's 7 joints or its link names."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from conftest import ROOT
from utils import SMALL, components

pytestmark = [pytest.mark.slow, pytest.mark.usefixtures("one_thread")]

JOINTS = [f"joint{i}" for i in range(1, 7)]


@pytest.fixture(scope="module")
def xarm(tmp_path_factory) -> dict[str, Path]:
    """The xArm6's sphere file (the coarse set, fast to fit), a data set and a prior, and a scene of its data."""
    import pybullet_data

    from gpd_viz.data.generate import GenConfig, run
    from gpd_viz.diffusion.train import TrainConfig, train
    from gpd_viz.sphere_fit import fit_robot, sphere_document

    folder = tmp_path_factory.mktemp("xarm6")
    urdf = Path(pybullet_data.getDataPath()) / "xarm" / "xarm6_robot.urdf"
    spheres = folder / "spheres.json"
    spheres.write_text(json.dumps(sphere_document(urdf, fit_robot(urdf, None), None)))
    config = GenConfig(
        families=("tabletop", "dresser"),
        scenes=2,
        problems_per_scene=3,
        shard_size=1,
        seed=1,
        time_limit=0.5,
        finger_opening=0.0,
        urdf=str(urdf),
        spheres=str(spheres),
    )
    run(config, folder / "data", workers=1, progress=False)
    prior = folder / "prior.pt"
    train(replace_t(SMALL), folder / "data", prior, TrainConfig(steps=5, batch_size=4, quiet=True))
    with np.load(folder / "data" / "shard_00000.npz") as shard:
        scene = json.loads(str(shard["scenes"]))[str(int(shard["scene_id"][0]))]
        path = shard["waypoints"][0]
    scene = {**scene, "start": path[0].tolist(), "goal": {"joints": path[-1].tolist()}}
    (folder / "scene.json").write_text(json.dumps(scene))
    return {"urdf": urdf, "data": folder / "data", "prior": prior, "scene": folder / "scene.json"}


def replace_t(config):
    import dataclasses

    return dataclasses.replace(config, T=8)  # a short schedule: the run below samples all of it


def test_the_data_and_the_prior_are_the_six_joint_arms(xarm):
    from gpd_viz.diffusion import load_checkpoint
    from gpd_viz.diffusion.dataset import load_dataset

    meta = json.loads((xarm["data"] / "dataset.json").read_text())
    assert meta["robot"] == {"urdf": str(xarm["urdf"]), "joints": JOINTS}
    data = load_dataset(xarm["data"], "polynomial")
    assert data.x.shape[1:] == (6, 8) and len(data.x) >= 2
    assert load_dataset(xarm["data"], "waypoint").x.shape[1:] == (6, 50)
    _, config, norm, card = load_checkpoint(xarm["prior"])
    assert config.channels == 6 and norm.low.shape == (6,) and card["robot"]["joints"] == JOINTS


def test_a_headless_run_of_its_scene_plans_and_records_its_joints(xarm, tmp_path):
    out = tmp_path / "xarm.rrd"
    command = [sys.executable, str(ROOT / "app.py"), "--scene", str(xarm["scene"]), "--record", str(out)]
    command += ["--headless", "--samples", "2", "--checkpoint", str(xarm["prior"])]
    result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode in (0, 1), result.stderr  # 1: recorded, but no plan passed
    assert f"wrote {out}" in result.stdout + result.stderr
    joints = components(out)["/world/robot_joints"]
    children = {child for batch in joints["Transform3D:child_frame"] for child in batch}
    assert {"link1", "link6"} <= children and not any(c.startswith("panda") for c in children)
    # The planned path's first waypoint is the scene's start: the recorded joint 1 turns as the start says.
    start = json.loads(xarm["scene"].read_text())["start"]
    quats = [
        q[0] for q, c in zip(joints["Transform3D:quaternion"], joints["Transform3D:child_frame"]) if c == ["link1"]
    ]
    angles = [2 * np.arctan2(q[2], q[3]) for q in quats]  # xArm6's joint 1 turns about z
    assert any(abs(a - start[0]) < 1e-4 for a in angles), (angles, start[0])


def test_the_panda_prior_is_refused_for_it(xarm, tmp_path):
    command = [sys.executable, str(ROOT / "app.py"), "--scene", str(xarm["scene"]), "--record", str(tmp_path / "x")]
    result = subprocess.run([*command, "--headless"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode != 0
    assert "gpd_panda.pt: a prior for franka_panda/panda.urdf" in result.stderr, result.stderr
