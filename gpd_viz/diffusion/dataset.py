"""Training data for the prior: the data generator's shards, and their normalisation.

A data set folder holds ``dataset.json`` (the generator's config, free-form) and
``shard_*.npz`` files, each with

    alpha      float32 (N, D, 8)   Bernstein control points (D: the robot's joints, 7 for the Panda)
    waypoints  float32 (N, 50, D)  the decoded trajectories
    scene_id   int64   (N,)

(other keys are ignored), or ``part_*.npz`` files that hold packed shards (:mod:`gpd_viz.data.packing`).
The model card's families come from ``dataset.json``
(``config.families`` as the generator writes it, or a top-level ``families``).

Normalisation follows Diffuser / MPD's LimitsNormalizer: per joint j, the min and
max over all trajectories and all positions map to [-1, 1],

    x_n = 2 (x - low_j) / (high_j - low_j) - 1.

Per joint (not per position) keeps the map the same affine function at every
position, so it commutes with the Bernstein decode (the columns of B sum to 1):
decode(normalise(alpha)) = normalise(decode(alpha)).
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..robot import PANDA_RECORD

MIN_RANGE = 1e-3  # rad; a joint that never moves in the data would otherwise divide by 0


@dataclass(frozen=True)
class Normalisation:
    """Per-joint limits low, high (C,) mapped to -1, +1; x is (..., C, L)."""

    low: torch.Tensor
    high: torch.Tensor

    @classmethod
    def fit(cls, x: torch.Tensor) -> Normalisation:
        """Limits of x (N, C, L) over trajectories and positions, widened to at least MIN_RANGE."""
        low, high = x.amin(dim=(0, 2)), x.amax(dim=(0, 2))  # (C,)
        pad = (MIN_RANGE - (high - low)).clamp_min(0) / 2
        return cls(low - pad, high + pad)

    def normalise(self, x: torch.Tensor) -> torch.Tensor:
        low, high = self._limits(x)
        return 2 * (x - low) / (high - low) - 1

    def denormalise(self, x: torch.Tensor) -> torch.Tensor:
        low, high = self._limits(x)
        return (x + 1) / 2 * (high - low) + low

    def _limits(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # (C, 1) so they broadcast along positions; moved to x's device and dtype.
        return (self.low.to(x.device, x.dtype)[:, None], self.high.to(x.device, x.dtype)[:, None])

    def to(self, device: torch.device | str) -> Normalisation:
        return Normalisation(self.low.to(device), self.high.to(device))

    def to_dict(self) -> dict:
        return {"kind": "minmax", "low": self.low.tolist(), "high": self.high.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> Normalisation:
        if not isinstance(d, dict) or d.get("kind") != "minmax" or "low" not in d or "high" not in d:
            raise ValueError(f"bad normalisation {d!r}: expected {{'kind': 'minmax', 'low': [...], 'high': [...]}}")
        low = torch.as_tensor(d["low"], dtype=torch.float32)
        high = torch.as_tensor(d["high"], dtype=torch.float32)
        if low.shape != high.shape or low.ndim != 1 or not bool((high > low).all()):
            raise ValueError(
                f"bad normalisation: low {d['low']} and high {d['high']} must be equal-length lists with high > low"
            )
        return cls(low, high)


@dataclass(frozen=True)
class TrainingData:
    x: torch.Tensor  # (N, D, L) float32, radians
    scenes: int  # distinct scene ids
    families: list[str]
    path: str
    config: dict  # dataset.json
    robot: dict  # {"urdf": file name, "joints": names in channel order}: dataset.json's "robot", else PANDA_RECORD


def load_dataset(directory: str | Path, space: str, limit: int | None = None) -> TrainingData:
    """All shards of a data set folder as one tensor for ``space`` plus what the model card needs; with
    ``limit``, only the first ``limit`` trajectories (parts in order, then loose shards in order): a fixed
    subset for a data-size curve, which the shards that a running datagen adds later do not change."""
    from ..data.packing import part_paths, read_part, shard_files, shard_index, warn_stray
    from .denoiser import Space

    space = Space.parse(space, "space")
    directory = Path(directory)
    if not directory.is_dir():
        raise FileNotFoundError(f"data set folder {directory} does not exist")
    meta_path = directory / "dataset.json"
    if not meta_path.is_file():
        raise FileNotFoundError(f"{meta_path} not found: not a data set folder")
    try:
        config = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{meta_path}: not valid JSON ({e})") from None
    if not isinstance(config, dict):
        raise ValueError(f"{meta_path}: expected a JSON object, got {type(config).__name__}")
    warn_stray(directory)
    parts = part_paths(directory)
    found = [read_part(path) for path in parts]
    packed = {int(k) for part in found for k in part["shards"]}
    # A shard both in a part and as a file was being packed when a pack stopped: the part holds it.
    found += [_read_shard(path) for path in shard_files(directory) if shard_index(path) not in packed]
    if not found:
        raise FileNotFoundError(f"no shard_*.npz or part_*.npz files in {directory}")

    if limit is not None and limit < 1:
        raise ValueError(f"limit must be >= 1 trajectories, got {limit}")
    xs, scene_ids = [], []
    for arrays in found:
        # The model wants joints along channels: (N, D, L).
        xs.append(arrays["alpha"] if space == Space.POLYNOMIAL else arrays["waypoints"].transpose(0, 2, 1))
        scene_ids.append(arrays["scene_id"])
    lengths = sorted({x.shape[-1] for x in xs if len(x)})
    if len(lengths) > 1:
        raise ValueError(f"{directory}: shards disagree on the {space} length: {lengths}")
    joints = sorted({x.shape[1] for x in xs if len(x)})
    if len(joints) > 1:
        raise ValueError(f"{directory}: shards disagree on the number of joints: {joints}")
    xs = [x for x in xs if len(x)] or xs
    x = torch.from_numpy(np.ascontiguousarray(np.concatenate(xs)[:limit], dtype=np.float32))
    scene_ids = np.concatenate(scene_ids)[:limit]
    if x.shape[0] == 0:
        raise ValueError(f"{directory}: the shards hold no trajectories")
    if limit is not None and x.shape[0] < limit:
        raise ValueError(f"{directory}: holds {x.shape[0]} trajectories, fewer than the {limit} asked for")
    inner = config.get("config")
    families = config.get("families", inner.get("families", []) if isinstance(inner, dict) else [])
    robot = config.get("robot", PANDA_RECORD)
    joints = robot.get("joints") if isinstance(robot, dict) else None
    if not isinstance(joints, list) or len(joints) != x.shape[1]:
        raise ValueError(
            f"{meta_path}: robot must name the data's {x.shape[1]} joints ({{'urdf': ..., 'joints': [...]}}), "
            f"got {robot!r}"
        )
    return TrainingData(x, int(np.unique(scene_ids).size), [str(f) for f in families], str(directory), config, robot)


def load_training_arrays(directory: str | Path, space: str) -> torch.Tensor:
    """(N, D, 8) control points for "polynomial", (N, D, 50) waypoints for "waypoint"; radians."""
    return load_dataset(directory, space).x


def _read_shard(path: Path) -> dict[str, np.ndarray]:
    """The arrays of one shard, checked for keys, shapes, agreement of N and finiteness."""
    wanted = ("alpha", "waypoints", "scene_id")
    try:
        with np.load(path, allow_pickle=False) as z:
            # Reading each member here (np.load is lazy) is what detects a truncated shard.
            arrays = {k: z[k] for k in wanted if k in z.files}
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as e:
        raise ValueError(f"{path}: not a readable .npz shard, truncated or corrupt ({e})") from None
    missing = [k for k in wanted if k not in arrays]
    if missing:
        raise ValueError(f"{path}: missing arrays {missing}")
    alpha, waypoints, scene_id = arrays["alpha"], arrays["waypoints"], arrays["scene_id"]
    n = scene_id.shape[0] if scene_id.ndim == 1 else -1
    if not (
        alpha.ndim == 3
        and alpha.shape[0] == n
        and alpha.shape[1] >= 1
        and waypoints.ndim == 3
        and waypoints.shape[0] == n
        and waypoints.shape[2] == alpha.shape[1]
    ):
        raise ValueError(
            f"{path}: expected alpha (N, D, c+1), waypoints (N, H, D), scene_id (N,); got "
            f"{alpha.shape}, {waypoints.shape}, {scene_id.shape}"
        )
    if not (np.isfinite(alpha).all() and np.isfinite(waypoints).all()):
        raise ValueError(f"{path}: alpha or waypoints contain NaN or inf")
    return arrays
