"""Helpers shared by several test modules (fixtures live in conftest.py)."""

import dataclasses
import json

import numpy as np
import torch

from conftest import SCENES
from gpd_viz import bernstein
from gpd_viz.diffusion import ModelConfig
from gpd_viz.robot import READY, Robot
from gpd_viz.scene import Box, Cylinder, JointGoal, Scene, Sphere, load_scene

SMALL = ModelConfig(base=8, groups=4, mults=(1, 2), time_dim=16)  # fast enough for every test

VALID = {
    "name": "demo",
    "robot": {"finger_opening": 0.04},
    "obstacles": [
        {"type": "box", "name": "table", "position": [0.6, 0, -0.01], "quaternion_xyzw": [0, 0, 0, 1],
         "size": [0.8, 1.2, 0.02]},
        {"type": "cylinder", "name": "can", "position": [0.5, 0.2, 0.1], "quaternion_xyzw": [0, 0, 0, 1],
         "radius": 0.05, "height": 0.2},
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
    return Scene("wall", (Box("wall", tuple(mid), (0, 0, 0.38268343, 0.92387953), (0.04, 0.3, 0.5)),),
                 READY, JointGoal(tuple(GOAL)))


def kernel_scene(name: str) -> Scene:
    """A bundled scene; dresser.json gets a sphere and a cylinder, so that it has every obstacle kind."""
    scene = load_scene(SCENES / name)
    if name == "dresser.json":  # a sphere and a tilted cylinder near the drawers
        extra = (Sphere("ball", (0.55, 0.1, 0.45), 0.06),
                 Cylinder("can", (0.5, -0.15, 0.35), (0.3, 0.0, 0.0, 0.954), 0.04, 0.2))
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


def write_lines(directory, n=64, shards=2, noise=0.02, seed=0):
    """A data set folder of straight joint-space lines (control points evenly spaced) plus noise."""
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    start, goal = rng.uniform(-1.5, 1.5, (2, n, 7))
    alpha = start[:, :, None] + (goal - start)[:, :, None] * np.linspace(0, 1, 8)
    alpha[:, :, 1:-1] += noise * rng.standard_normal((n, 7, 6))
    alpha = alpha.astype(np.float32)
    waypoints = bernstein.decode(torch.from_numpy(alpha)).numpy().transpose(0, 2, 1)  # (n, 50, 7)
    (directory / "dataset.json").write_text(json.dumps({"config": {"families": ["lines"]}}))
    for k, idx in enumerate(np.array_split(np.arange(n), shards)):
        np.savez(directory / f"shard_{k:05d}.npz", alpha=alpha[idx], waypoints=waypoints[idx],
                 scene_id=(idx // 4).astype(np.int64), kind=np.array(["task_task"] * len(idx)))
    return alpha, waypoints
