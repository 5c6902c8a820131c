"""What the scene families share: hand targets and obstacle boxes posed in the robot base frame.

Hand orientations are rotation matrices whose columns are the hand axes in the world; the Panda's
hand z is its approach axis and its fingers open along hand y.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..geometry import matrix_to_quaternion_xyzw
from ..scene import Box

GRASP_DEPTH = 0.105  # m from the hand frame to the point between the fingertips (panda_grasptarget)


@dataclass(frozen=True)
class Target:
    position: np.ndarray  # (3,) hand position
    rotation: np.ndarray  # (3, 3) hand orientation, columns = hand axes in the world
    region: int = 0  # the cubby cell, open drawer, shelf or table half it lies in


def rz(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ry(pitch: float) -> np.ndarray:
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def quat(rotation: np.ndarray) -> tuple[float, ...]:
    return tuple(float(v) for v in matrix_to_quaternion_xyzw(torch.as_tensor(rotation, dtype=torch.float64)))


def box(name: str, center, size, yaw: float = 0.0, rotation: np.ndarray | None = None) -> Box:
    """A box at ``center`` turned by ``yaw`` about z, or by a full ``rotation`` (3, 3) when given."""
    turn = rz(yaw) if rotation is None else rotation
    return Box(name, tuple(float(v) for v in center), quat(turn), tuple(float(v) for v in size))


_DOWN = np.diag([1.0, -1.0, -1.0])  # hand z (the approach axis) pointing down


def down(yaw: float) -> np.ndarray:
    """A hand pointing down, turned by ``yaw`` about the vertical."""
    return rz(yaw) @ _DOWN


def side(heading: float, fingers_vertical: bool = False) -> np.ndarray:
    """A hand approaching horizontally along ``heading`` (rad about z); the fingers open horizontally
    (around a standing can) unless ``fingers_vertical``."""
    z = np.array([np.cos(heading), np.sin(heading), 0.0])
    y = np.array([-np.sin(heading), np.cos(heading), 0.0])
    if fingers_vertical:
        y = np.array([0.0, 0.0, 1.0])
    return np.stack([np.cross(y, z), y, z], axis=1)
