"""Helpers shared by several test modules (fixtures live in conftest.py)."""

import contextlib
import dataclasses
import io
import json
import math
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from PIL import Image

from conftest import ROOT, SCENES
from gpd_viz import bernstein
from gpd_viz.diffusion import ModelConfig
from gpd_viz.robot import READY, Robot
from gpd_viz.scene import Box, Cylinder, JointGoal, Scene, Sphere, load_scene
from gpd_viz.viz import browser
from gpd_viz.viz.browser import (  # noqa: F401 - the tests import these from here
    CHROMIUM,
    RENDER_TIMEOUT,
    RUN_VIEWPORT,
    START_TIMEOUT,
    choose,
    free_port,
    open_page,
)

SMALL = ModelConfig(base=8, groups=4, mults=(1, 2), time_dim=16)  # fast enough for every test

VALID = {
    "name": "demo",
    "robot": {"finger_opening": 0.04},
    "obstacles": [
        {
            "type": "box",
            "name": "table",
            "position": [0.6, 0, -0.01],
            "quaternion_xyzw": [0, 0, 0, 1],
            "size": [0.8, 1.2, 0.02],
        },
        {
            "type": "cylinder",
            "name": "can",
            "position": [0.5, 0.2, 0.1],
            "quaternion_xyzw": [0, 0, 0, 1],
            "radius": 0.05,
            "height": 0.2,
        },
        {"type": "sphere", "name": "ball", "position": [0.4, -0.3, 0.2], "radius": 0.05},
    ],
    "start": [0, -0.785, 0, -2.356, 0, 1.571, 0.785],
    "goal": {"joints": [0.3, -0.5, 0, -2.0, 0, 1.6, 0.785]},
}


GOAL = np.array(READY) + np.array([1.5, 0.3, 0, 0.4, 0, 0, 0])


def wall_scene():
    """A wall in the straight-line path of the hand between start and goal."""
    robot = Robot()
    mid = robot.link_pose(torch.tensor((np.array(READY) + GOAL) / 2, dtype=torch.float32))[:3, 3].tolist()
    return Scene(
        "wall",
        (Box("wall", tuple(mid), (0, 0, 0.38268343, 0.92387953), (0.04, 0.3, 0.5)),),
        READY,
        JointGoal(tuple(GOAL)),
    )


def kernel_scene(name: str) -> Scene:
    """A bundled scene; dresser.json gets a sphere and a cylinder, so that it has every obstacle kind."""
    scene = load_scene(SCENES / name)
    if name == "dresser.json":  # a sphere and a tilted cylinder near the drawers
        extra = (
            Sphere("ball", (0.55, 0.1, 0.45), 0.06),
            Cylinder("can", (0.5, -0.15, 0.35), (0.3, 0.0, 0.0, 0.954), 0.04, 0.2),
        )
        scene = dataclasses.replace(scene, obstacles=scene.obstacles + extra)
    return scene


def scattered_trajectories(scene, guides: int, samples: int, noise: float, dtype: torch.dtype, seed: int = 0):
    """(G, N, 50, 7) polynomials scattered about the straight start-goal line."""
    g = torch.Generator().manual_seed(seed)
    start = torch.tensor(scene.start, dtype=torch.float64)
    goal = torch.tensor(scene.goal.joints if hasattr(scene.goal, "joints") else scene.start, dtype=torch.float64)
    line = start[:, None] + (goal - start)[:, None] * torch.linspace(0, 1, 8, dtype=torch.float64)
    alpha = line + noise * torch.randn(guides, samples, 7, 8, generator=g, dtype=torch.float64)
    alpha[..., 0], alpha[..., -1] = start, goal
    return (alpha @ bernstein.basis(dtype=torch.float64)).transpose(-1, -2).to(dtype).contiguous()


def write_lines(directory, n=64, shards=2, noise=0.02, seed=0, robot=None):
    """A data set folder of straight joint-space lines (control points evenly spaced) plus noise; ``robot``
    (dataset.json's record, {"urdf", "joints"}) sets the joint count, else the record is left out (the Panda)."""
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    dof = 7 if robot is None else len(robot["joints"])
    start, goal = rng.uniform(-1.5, 1.5, (2, n, dof))
    alpha = start[:, :, None] + (goal - start)[:, :, None] * np.linspace(0, 1, 8)
    alpha[:, :, 1:-1] += noise * rng.standard_normal((n, dof, 6))
    alpha = alpha.astype(np.float32)
    waypoints = bernstein.decode(torch.from_numpy(alpha)).numpy().transpose(0, 2, 1)  # (n, 50, dof)
    meta = {"config": {"families": ["lines"]}, **({} if robot is None else {"robot": robot})}
    (directory / "dataset.json").write_text(json.dumps(meta))
    for k, idx in enumerate(np.array_split(np.arange(n), shards)):
        np.savez(
            directory / f"shard_{k:05d}.npz",
            alpha=alpha[idx],
            waypoints=waypoints[idx],
            scene_id=(idx // 4).astype(np.int64),
            kind=np.array(["task_task"] * len(idx)),
        )
    return alpha, waypoints


def write_failure_records(path: Path) -> Path:
    """A bench --json file at ``path`` of real records of the hard-set benchmark: a gpd collision, an rrt-connect
    timeout, a gpds stitch failure and a success, then records this checkout cannot open."""
    records = json.loads((ROOT / "docs" / "bench" / "hard_cpu_2026-12-15.json").read_text())["records"]

    def first(planner: str, mark: str | None) -> dict:
        return next(
            r
            for r in records
            if r["planner"] == planner and (r["success"] if mark is None else mark in (r["failure"] or ""))
        )

    chosen = [
        first("gpd", "collides with"),
        first("rrt-connect", "no path"),
        first("gpds", "no stitch"),
        first("gpd", None),
    ]
    elsewhere = dict(chosen[0], replay=chosen[0]["replay"].replace("scenes/", "/elsewhere/scenes/"), seed=5)
    older = {k: v for k, v in chosen[0].items() if k != "replay"}
    invalid = dict(chosen[0], failure="invalid problem: goal: joint limit")
    path.write_text(json.dumps({"options": {}, "records": [*chosen, elsewhere, older, invalid]}))
    return path


# ----------------------------------------------------------------------------- the app in a real browser

SMALL_VIEWPORT = {"width": 560, "height": 400}  # software WebGL's CPU per frame grows with the pixels drawn
RUN_TIMEOUT = 240.0  # s: a 64-step run on a busy 2-core machine

needs_chromium = pytest.mark.skipif(not CHROMIUM.exists(), reason=f"{CHROMIUM} is missing (apt-get install chromium)")


@contextlib.contextmanager
def start_app(args: list[str], logs: Path):
    """``python app.py ARGS`` of this checkout on a free port, yielded (URL, process) once it serves."""
    with browser.start_app(args, logs, ROOT) as started:
        yield started


def pixels(png: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def colour_counts(rgb: np.ndarray) -> dict[str, int]:
    """Pixels of the colours only the scene has, plus overall measures of a non-blank image.

    The thresholds in the tests are far above what the page's own widgets (the green
    "connected" icon, the orange notice bar, the axes gizmo) contribute.
    """
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    quantized = (rgb // 16).reshape(-1, 3)
    return {
        "distinct": len(np.unique(quantized, axis=0)),
        "std": int(rgb.std()),
        "ghost": int(((g > r + 40) & (g > b + 20)).sum()),  # the translucent green goal robot
        "obstacles": int(((r > b + 40) & (r > 100)).sum()),  # tan box, red sphere
        "pixels": int(r.size),
    }


WAIT_S = 120.0  # s: the longest a test waits for the app to reach a state


def wait_until(condition, what: str, timeout: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:.0f} s waiting for {what}")
        time.sleep(0.05)


def shown_joints(robot) -> np.ndarray:
    """The 7 arm joints a drawn robot stands at, read back from its joint frames in the server's scene.

    Each joint frame is posed at its URDF origin times a turn about the joint's axis (z for every
    Panda joint), so the angle is the turn left after undoing the origin's rotation.
    """
    import viser.transforms as vtf

    from gpd_viz.robot import ARM_JOINTS

    # viser's ViserUrdf has no public read-back of what it shows: its URDF and joint frames are private.
    urdf = robot._urdf
    joints = dict(zip(urdf.joint_map, robot._joint_frames))
    angles = []
    for name in ARM_JOINTS:
        joint = urdf.joint_map[name]
        assert np.allclose(joint.axis, [0, 0, 1])
        local = joint.origin[:3, :3].T @ vtf.SO3(np.asarray(joints[name].wxyz, dtype=np.float64)).as_matrix()
        angles.append(math.atan2(local[1, 0], local[0, 0]))
    return np.array(angles)


def steps_per_entity(path: Path) -> dict[str, set[int]]:
    """Every entity path in the recording, with the diffusion_step values it has data at."""
    from rerun.chunk import RrdReader

    steps: dict[str, set[int]] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        values = steps.setdefault(str(chunk.entity_path), set())
        if "diffusion_step" in batch.schema.names:
            values.update(batch.column("diffusion_step").to_pylist())
    return steps


def components(path: Path, store=None) -> dict[str, dict[str, list]]:
    """Every entity's components in ``path`` (the recording, or the given store): name -> one batch a row."""
    from rerun.chunk import RrdReader

    found: dict[str, dict[str, list]] = {}
    for chunk in RrdReader(path).stream(store=store):
        batch = chunk.to_record_batch()
        entity = found.setdefault(str(chunk.entity_path), {})
        for name in batch.schema.names:
            if ":" in name:  # Archetype:field; not the row ids and time columns
                entity.setdefault(name, []).extend(batch.column(name).to_pylist())
    return found


def xarm6_scene(folder: Path) -> Path:
    """A scene file for pybullet_data's xArm6 (6 joints) in ``folder``, with a one-sphere model of its tool link:
    enough to load and check, not to plan well."""
    import pybullet_data

    urdf = Path(pybullet_data.getDataPath()) / "xarm" / "xarm6_robot.urdf"
    spheres = {"link6": [{"center": [0.0, 0.0, 0.0], "radius": 0.05}]}
    (folder / "xarm6_spheres.json").write_text(json.dumps({"obstacle_spheres": spheres, "self_spheres": spheres}))
    scene = {
        "robot": {"urdf": str(urdf), "spheres": "xarm6_spheres.json", "finger_opening": 0.0},
        "obstacles": [],
        "start": [0.0, 0.3, -0.6, 0.0, 0.3, 0.0],
        "goal": {"joints": [0.5, 0.3, -0.6, 0.0, 0.3, 0.0]},
    }
    path = folder / "xarm6.json"
    path.write_text(json.dumps(scene))
    return path
