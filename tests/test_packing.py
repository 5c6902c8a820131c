"""Packed data sets: what training reads is what the shards held, and generation resumes around the parts."""

import dataclasses
import subprocess
import sys

import numpy as np
import pytest
import torch

from conftest import ROOT
from gpd_viz.data.generate import GenConfig, prepare, run, shard_path, summarise
from gpd_viz.data.packing import LEVELS, pack, part_paths, read_part
from gpd_viz.diffusion.dataset import load_dataset

SMALL = GenConfig(
    families=("tabletop", "dresser"), scenes=3, problems_per_scene=3, shard_size=1, seed=5, time_limit=0.5
)


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    out = tmp_path_factory.mktemp("packing") / "data"
    run(SMALL, out, workers=2, progress=False)
    return out


def _copy(src, dst):
    dst.mkdir()
    for path in src.iterdir():
        (dst / path.name).write_bytes(path.read_bytes())
    return dst


def test_a_packed_set_trains_on_what_its_shards_held(generated, tmp_path):
    out = _copy(generated, tmp_path / "data")
    before = {space: load_dataset(out, space) for space in ("polynomial", "waypoint")}
    summary = summarise(out)
    bytes_before = sum(p.stat().st_size for p in out.glob("shard_*.npz"))
    parts = pack(out)
    assert [p.name for p in parts] == ["part_000.npz"] and not list(out.glob("shard_*.npz"))
    assert parts[0].stat().st_size < bytes_before / 5
    assert summarise(out) == summary
    part = read_part(parts[0])
    bound = (part["alpha_high"] - part["alpha_low"]).max() / LEVELS / 2 + 1e-6  # the quantum, and float32
    for space, old in before.items():
        new = load_dataset(out, space)
        assert new.x.shape == old.x.shape and new.scenes == old.scenes and new.families == old.families
        assert torch.allclose(new.x, old.x, atol=bound, rtol=0)
        assert not torch.equal(new.x, old.x)  # the check can fail: the codes are not the floats
    assert prepare(SMALL, out) == []  # the parts' shards count as finished


def test_a_set_grows_after_packing(generated, tmp_path):
    out = _copy(generated, tmp_path / "data")
    pack(out)
    more = dataclasses.replace(SMALL, scenes=4)
    assert prepare(more, out) == [3]
    run(more, out, workers=1, progress=False)
    assert [p.name for p in pack(out)] == ["part_001.npz"]
    assert summarise(out)["shards"] == 4 and summarise(out)["scenes"] == 4
    ids = np.concatenate([read_part(p)["scene_id"] for p in part_paths(out)])
    assert set(ids.tolist()) <= {0, 1, 2, 3} and 3 in ids
    assert pack(out) == []  # nothing left to pack


def test_a_pack_that_stopped_loses_and_doubles_nothing(generated, tmp_path):
    """A shard still on disk beside the part that holds it is read once, and the next pack removes it."""
    out = _copy(generated, tmp_path / "data")
    kept = shard_path(out, 1).read_bytes()
    n = len(load_dataset(out, "polynomial").x)
    pack(out)
    shard_path(out, 1).write_bytes(kept)
    assert len(load_dataset(out, "polynomial").x) == n
    assert pack(out) == [] and not shard_path(out, 1).exists()


def test_a_corrupt_part_is_named(generated, tmp_path):
    out = _copy(generated, tmp_path / "data")
    (part,) = pack(out)
    part.write_bytes(part.read_bytes()[: part.stat().st_size // 2])
    with pytest.raises(ValueError, match="part_000.npz: not a readable part file"):
        load_dataset(out, "polynomial")


def test_pack_command(generated, tmp_path):
    out = _copy(generated, tmp_path / "data")
    done = subprocess.run(
        [sys.executable, "-m", "gpd_viz", "pack", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert "part_000.npz:" in done.stdout and "of 3 shards" in done.stdout
    missing = subprocess.run(
        [sys.executable, "-m", "gpd_viz", "pack", str(tmp_path / "nothing")], cwd=ROOT, capture_output=True, text=True
    )
    assert missing.returncode != 0 and "dataset.json not found" in missing.stderr


def test_a_six_joint_set_packs_and_reads_back_with_its_joint_count(tmp_path):
    """Parts take the joint count from their shards (here the xArm6's 6), also beside a shard without data."""
    import json

    from gpd_viz import bernstein

    out = tmp_path / "six"
    out.mkdir()
    joints = [f"joint{i}" for i in range(1, 7)]
    (out / "dataset.json").write_text(json.dumps({"config": {}, "robot": {"urdf": "xarm6.urdf", "joints": joints}}))
    rng = np.random.default_rng(0)
    for k, n in enumerate((5, 0, 3)):
        alpha = rng.uniform(-1, 1, (n, 6, 8)).astype(np.float32)
        np.savez(
            out / f"shard_{k:05d}.npz",
            alpha=alpha,
            waypoints=bernstein.decode(torch.from_numpy(alpha)).transpose(-1, -2).numpy(),
            scene_id=np.full(n, k, dtype=np.int64),
            kind=np.array(["task_task"] * n),
            stats=np.array(json.dumps({"solved": n})),
            fit_errors=np.zeros(n, dtype=np.float32),
        )
    before = load_dataset(out, "polynomial").x
    pack(out)
    after = load_dataset(out, "polynomial")
    assert after.x.shape == before.shape == (8, 6, 8) and after.robot["joints"] == joints
    assert torch.allclose(after.x, before, atol=2 / LEVELS, rtol=0)
    assert load_dataset(out, "waypoint").x.shape == (8, 6, 50)


def _one_shard_set(out, n=4):
    """A Panda data set folder holding one hand-made shard of ``n`` trajectories."""
    import json

    from gpd_viz import bernstein

    out.mkdir()
    (out / "dataset.json").write_text(json.dumps({"config": {}}))
    alpha = np.random.default_rng(0).uniform(-1, 1, (n, 7, 8)).astype(np.float32)
    np.savez(
        out / "shard_00000.npz",
        alpha=alpha,
        waypoints=bernstein.decode(torch.from_numpy(alpha)).transpose(-1, -2).numpy(),
        scene_id=np.zeros(n, dtype=np.int64),
        kind=np.array(["task_task"] * n),
        stats=np.array(json.dumps({"solved": n})),
        fit_errors=np.zeros(n, dtype=np.float32),
    )
    return out


@pytest.mark.parametrize("name", ["shard_abc.npz", "part_abc.npz", "part_000 copy.npz"])
def test_a_file_not_named_as_a_shard_or_part_is_left_out_with_a_warning(tmp_path, name, capsys):
    out = _one_shard_set(tmp_path / "data")
    stray = out / name
    stray.write_bytes((out / "shard_00000.npz").read_bytes())
    done = subprocess.run(
        [sys.executable, "-m", "gpd_viz", "pack", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    warning = f"warning: {stray} is not named as a shard (shard_NNNNN.npz) or a part (part_NNN.npz); left out"
    assert warning in done.stderr
    assert "part_000.npz: 4 trajectories of 1 shards" in done.stdout and stray.exists()
    capsys.readouterr()
    assert len(load_dataset(out, "polynomial").x) == 4  # training reads the part, not the stray file
    assert warning in capsys.readouterr().err  # and says so


@pytest.mark.parametrize(
    "array, value, words",
    [
        ("alpha_low", np.full(7, np.nan), "alpha_low must be finite; got [nan, nan"),
        ("alpha_high", np.ones(3), "expected alpha_high float (7,), one a joint; got float64 (3,)"),
        ("alpha_low", np.zeros(7, dtype=np.int64), "expected alpha_low float (7,), one a joint; got int64 (7,)"),
    ],
)
def test_a_part_with_bad_joint_ranges_is_named_before_training(tmp_path, capsys, array, value, words):
    from gpd_viz.cli import main

    out = _one_shard_set(tmp_path / "data")
    (part,) = pack(out)
    with np.load(part) as z:
        arrays = {k: z[k] for k in z.files}
    np.savez_compressed(part, **{**arrays, array: value})
    checkpoint = tmp_path / "prior.pt"
    assert main(["train", str(out), "--out", str(checkpoint), "--steps", "1", "--device", "cpu", "-q"]) == 2
    assert capsys.readouterr().err.startswith(f"error: {part}: {words}")
    assert not checkpoint.exists()
