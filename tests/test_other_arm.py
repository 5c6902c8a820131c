"""A 6-joint arm, the xArm6 of pybullet_data, through the whole pipeline at a tiny scale: its spheres fitted,
a few expert trajectories generated, a prior trained on them, and a headless run recorded with that prior.
Nothing on the way may assume the Panda's 7 joints or its link names."""

from __future__ import annotations

import dataclasses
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


def gpd_viz(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "gpd_viz", *args], cwd=ROOT, capture_output=True, text=True, timeout=900
    )


@pytest.fixture(scope="module")
def xarm(tmp_path_factory) -> dict[str, Path]:
    """The xArm6 prepared (the default coarse spheres), a data set and a prior of it, a scene of its data."""
    import pybullet_data

    from gpd_viz.diffusion.train import TrainConfig, train

    folder = tmp_path_factory.mktemp("xarm6")
    urdf = Path(pybullet_data.getDataPath()) / "xarm" / "xarm6_robot.urdf"
    robot = folder / "robots" / "xarm6"
    result = gpd_viz("robot", "prepare", str(urdf), "--out", str(robot))
    assert result.returncode == 0, result.stderr
    assert "self-collision sphere pairs" in result.stdout
    data = folder / "data"
    result = gpd_viz(
        *("datagen", "--out", str(data), "--robot", str(robot), "--families", "tabletop,dresser", "--scenes", "2"),
        *("--problems-per-scene", "3", "--shard-size", "1", "--seed", "1", "--time-limit", "0.5"),
        *("--finger-opening", "0", "--workers", "1", "-q"),
    )
    assert result.returncode == 0, result.stderr
    prior = folder / "prior.pt"
    train(dataclasses.replace(SMALL, T=8), data, prior, TrainConfig(steps=5, batch_size=4, quiet=True))
    with np.load(data / "shard_00000.npz") as shard:
        scene = json.loads(str(shard["scenes"]))[str(int(shard["scene_id"][0]))]
        path = shard["waypoints"][0]
    assert scene["robot"]["card"] == str(robot)  # the data's scenes name the prepared robot
    scene = {**scene, "start": path[0].tolist(), "goal": {"joints": path[-1].tolist()}}
    (folder / "scene.json").write_text(json.dumps(scene))
    return {"urdf": urdf, "robot": robot, "data": data, "prior": prior, "scene": folder / "scene.json"}


def test_the_data_and_the_prior_are_the_six_joint_arms(xarm):
    from gpd_viz.diffusion import load_checkpoint
    from gpd_viz.diffusion.dataset import load_dataset

    meta = json.loads((xarm["data"] / "dataset.json").read_text())
    assert meta["robot"] == {"urdf": "pybullet_data:xarm/xarm6_robot.urdf", "joints": JOINTS}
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


def test_its_test_problems_name_the_prepared_robot_relative_to_themselves(xarm, tmp_path):
    from gpd_viz.robot import scene_robot
    from gpd_viz.scene import load_scene

    out = tmp_path / "sets"
    result = gpd_viz(
        *("testset", "--robot", str(xarm["robot"]), "--out", str(out), "--per-family", "1"),
        *("--families", "tabletop", "--clock", "cpu", "-q"),
    )
    assert result.returncode == 0, result.stderr
    path = out / "tabletop" / "tabletop_0000.json"
    card = json.loads(path.read_text())["robot"]["card"]
    assert not Path(card).is_absolute() and (path.parent / card).resolve() == xarm["robot"].resolve()
    scene = load_scene(path)
    assert len(scene.start) == 6 and scene_robot(scene).joint_names == tuple(JOINTS)


def test_the_panda_prior_is_refused_for_it(xarm, tmp_path):
    command = [sys.executable, str(ROOT / "app.py"), "--scene", str(xarm["scene"]), "--record", str(tmp_path / "x")]
    result = subprocess.run([*command, "--headless"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert result.returncode != 0
    assert "gpd_panda.pt: a prior for pybullet_data:franka_panda/panda.urdf" in result.stderr, result.stderr
