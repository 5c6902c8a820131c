"""A data set's finished shards packed into compact part files, small enough to keep in git.

A shard carries everything a generator run knows (waypoints, the scenes as JSON, per-problem kinds);
training reads only the control points. ``pack(folder)`` moves every finished ``shard_*.npz`` of a data
set folder into ``part_NNN.npz`` files of at most ``PART_TRAJECTORIES`` trajectories, each with

    alpha_q              uint16 (N, D, 8)  control points, quantised per joint over [alpha_low, alpha_high]
    alpha_low, alpha_high float64 (D,)     (D: the robot's joints, 7 for the Panda)
    scene_id             int64 (N,)
    kind                 uint8 (N,)        index into ``kinds``
    kinds                str (K,)
    shards               int64 (S,)        the shard indices the part holds (shards without data too)
    stats                JSON: each of those shards' outcome counts, by index
    fit_errors           float32 (P,)

about 120 bytes per trajectory, a tenth of a shard's. A control point comes back within
``(alpha_high - alpha_low) / 65535 / 2`` of its value (under 5e-5 rad for the Panda's ranges);
the waypoints are its Bernstein decode, as the generator made them, and the scenes are remade
from the data set's seed (scene ``i`` from ``(seed, i)``). The generator counts the parts' shards
as finished, so a data set grows over several sittings: generate, pack, commit, and resume.
"""

from __future__ import annotations

import json
import os
import re
import sys
import zipfile
import zlib
from pathlib import Path

import numpy as np
import torch

from .. import bernstein

PART_TRAJECTORIES = 100_000  # about 12 MB a part: under the repository's file limit
LEVELS = 65535


# As the generator names a finished shard and pack a part: not shard_K.tmp.npz, one still being written
# (renamed when done), nor a copy someone made (shard_abc.npz, part_003 copy.npz), which is not the set's.
_SHARD_NAME = re.compile(r"shard_\d+\.npz")
_PART_NAME = re.compile(r"part_\d+\.npz")


def part_paths(folder: Path) -> list[Path]:
    return sorted(p for p in Path(folder).glob("part_*.npz") if _PART_NAME.fullmatch(p.name))


def shard_files(folder: Path) -> list[Path]:
    return sorted(p for p in Path(folder).glob("shard_*.npz") if _SHARD_NAME.fullmatch(p.name))


def warn_stray(folder: Path) -> None:
    """Say which files look like a shard or a part but are not named as one: they are left out, not read."""
    folder = Path(folder)
    for path in sorted([*folder.glob("shard_*.npz"), *folder.glob("part_*.npz")]):
        if not (path.name.endswith(".tmp.npz") or _SHARD_NAME.fullmatch(path.name) or _PART_NAME.fullmatch(path.name)):
            print(
                f"warning: {path} is not named as a shard (shard_NNNNN.npz) or a part (part_NNN.npz); left out",
                file=sys.stderr,
            )


def shard_index(path: Path) -> int:
    """``shard_00012.npz`` -> 12."""
    return int(path.name.split("_")[1].split(".")[0])


def packed_shards(folder: Path) -> set[int]:
    """The shard indices that the folder's parts hold."""
    done: set[int] = set()
    for path in part_paths(folder):
        done.update(int(k) for k in read_part_arrays(path)["shards"])
    return done


def quantise(alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, D, L) radians -> uint16 codes and the per-joint low, high they span."""
    low, high = alpha.min(axis=(0, 2)).astype(np.float64), alpha.max(axis=(0, 2)).astype(np.float64)
    span = np.where(high > low, high - low, 1.0)[:, None]
    codes = np.rint((alpha - low[:, None]) / span * LEVELS)
    return codes.astype(np.uint16), low, high


def dequantise(codes: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    span = np.where(high > low, high - low, 1.0)[:, None]
    return codes.astype(np.float64) / LEVELS * span + low[:, None]


def read_part(path: Path) -> dict[str, np.ndarray]:
    """A part's arrays, checked, with ``alpha`` (N, D, 8) and ``waypoints`` (N, 50, D) float32 restored."""
    arrays = read_part_arrays(path)
    alpha = dequantise(arrays["alpha_q"], arrays["alpha_low"], arrays["alpha_high"])
    arrays["alpha"] = alpha.astype(np.float32)
    dof = alpha.shape[1]
    waypoints = bernstein.decode(torch.from_numpy(alpha)).transpose(-1, -2) if len(alpha) else torch.zeros(0, 50, dof)
    arrays["waypoints"] = waypoints.numpy().astype(np.float32)
    return arrays


def read_part_arrays(path: Path) -> dict[str, np.ndarray]:
    """A part's stored arrays, checked, without restoring the trajectories (for its shards and counts)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}  # reading each member is what detects a truncated file
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError, ValueError) as e:
        raise ValueError(f"{path}: not a readable part file, truncated or corrupt ({e})") from None
    wanted = ("alpha_q", "alpha_low", "alpha_high", "scene_id", "kind", "kinds", "shards", "stats", "fit_errors")
    missing = [k for k in wanted if k not in arrays]
    if missing:
        raise ValueError(f"{path}: missing arrays {missing}")
    codes = arrays["alpha_q"]
    n = len(arrays["scene_id"])
    if codes.dtype != np.uint16 or codes.ndim != 3 or codes.shape[0] != n:
        raise ValueError(f"{path}: expected alpha_q uint16 (N, D, L) with N = {n}; got {codes.dtype} {codes.shape}")
    dof = codes.shape[1]
    for name in ("alpha_low", "alpha_high"):  # each joint's range: a bad one decodes every trajectory wrong
        bound = arrays[name]
        if bound.dtype.kind != "f" or bound.shape != (dof,):
            raise ValueError(f"{path}: expected {name} float ({dof},), one a joint; got {bound.dtype} {bound.shape}")
        if not np.isfinite(bound).all():
            raise ValueError(f"{path}: {name} must be finite; got {bound.tolist()}")
    return arrays


def _shard_arrays(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {
            "alpha": z["alpha"],
            "scene_id": z["scene_id"],
            "kind": z["kind"],
            "stats": json.loads(str(z["stats"])),
            "fit_errors": z["fit_errors"],
        }


def _write_part(path: Path, shards: list[tuple[int, dict]]) -> None:
    found = [s["alpha"] for _, s in shards if len(s["alpha"])]
    dof = found[0].shape[1] if found else 7  # parts of shards without data hold no joints to count
    alpha = np.concatenate(found).reshape(-1, dof, 8) if found else np.zeros((0, dof, 8))
    kind = np.concatenate([s["kind"] for _, s in shards]).astype(str)
    kinds, codes = np.unique(kind, return_inverse=True)
    empty = (np.zeros((0, dof, 8), np.uint16), np.zeros(dof), np.ones(dof))
    alpha_q, low, high = quantise(alpha) if len(alpha) else empty
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(
        tmp,
        alpha_q=alpha_q,
        alpha_low=low,
        alpha_high=high,
        scene_id=np.concatenate([s["scene_id"] for _, s in shards]).astype(np.int64),
        kind=codes.astype(np.uint8),
        kinds=kinds,
        shards=np.array([k for k, _ in shards], dtype=np.int64),
        stats=np.array(json.dumps({str(k): s["stats"] for k, s in shards})),
        fit_errors=np.concatenate([s["fit_errors"] for _, s in shards]).astype(np.float32),
    )
    os.replace(tmp, path)


def pack(folder: str | Path) -> list[Path]:
    """Move the folder's finished shards into new part files; returns the parts written.

    A shard is deleted only once the part that holds it is written, so an interrupted pack loses nothing
    (a shard found in a part and as a file is left for the next pack, which deletes it).
    """
    folder = Path(folder)
    if not (folder / "dataset.json").is_file():
        raise FileNotFoundError(f"{folder}/dataset.json not found: not a data set folder")
    done = packed_shards(folder)
    warn_stray(folder)
    files = shard_files(folder)
    for path in files:
        if shard_index(path) in done:
            path.unlink()
    files = [p for p in files if shard_index(p) not in done]
    written: list[Path] = []
    batch: list[tuple[int, dict]] = []
    size = 0
    number = max((int(p.stem.split("_")[1]) for p in part_paths(folder)), default=-1) + 1

    def flush() -> None:
        nonlocal batch, size, number
        path = folder / f"part_{number:03d}.npz"
        _write_part(path, batch)
        for k, _ in batch:
            (folder / f"shard_{k:05d}.npz").unlink()
        written.append(path)
        batch, size, number = [], 0, number + 1

    for path in files:
        try:
            arrays = _shard_arrays(path)
        except Exception as e:  # any damage (np.load raises several kinds): the generator makes it again
            print(f"warning: {path} is damaged ({e}); left for the generator to make again")
            continue
        if batch and size + len(arrays["alpha"]) > PART_TRAJECTORIES:
            flush()
        batch.append((shard_index(path), arrays))
        size += len(arrays["alpha"])
    if batch:
        flush()
    return written
