"""Training the prior: loss goes down, resuming continues exactly, bad input, CLI, torchrun."""

import argparse
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
import torch

from conftest import ROOT
from gpd_viz.diffusion import ModelConfig, TemporalUNet, cosine_schedule, load_checkpoint, sample_prior
from gpd_viz.diffusion.checkpoint import read_torch_file
from gpd_viz.diffusion.train import TrainConfig, register, train
from utils import SMALL, write_lines

pytestmark = pytest.mark.usefixtures("one_thread")


def fast(**changes) -> TrainConfig:
    """Small batches, a high learning rate, no progress bar."""
    return TrainConfig(**{"batch_size": 16, "lr": 1e-3, "quiet": True, **changes})


def test_training_reduces_the_loss_and_the_prior_learns_lines(tmp_path):
    write_lines(tmp_path / "data", n=512, noise=0.01)
    result = train(
        ModelConfig(),
        tmp_path / "data",
        tmp_path / "prior.pt",
        TrainConfig(steps=300, batch_size=64, lr=2e-3, save_every=100, quiet=True),
    )
    first, last = np.mean(result.losses[:20]), np.mean(result.losses[-50:])
    assert result.step == 300 and len(result.losses) == 300
    assert last < 0.5 * first, (first, last)

    model, config, norm, card = load_checkpoint(tmp_path / "prior.pt", expected_space="polynomial")
    assert card["steps"] == 300 and card["data"]["trajectories"] == 512 and card["data"]["scenes"] == 128
    start, goal = torch.full((7,), -1.0), torch.full((7,), 1.0)
    line = start[:, None] + (goal - start)[:, None] * torch.linspace(0, 1, 8)

    def off_line(m):  # mean distance of the interior control points from the line, rad
        x = sample_prior(m, cosine_schedule(config.T), norm, 32, start, goal, torch.Generator().manual_seed(0))
        return (x - line)[..., 1:-1].abs().mean()

    # 300 steps do not make a good prior, but one clearly better than an untrained one (about 1.1 rad).
    assert off_line(model) < 0.6 * off_line(TemporalUNet(config).eval())


def test_resume_continues_exactly_where_it_stopped(tmp_path):
    """The resumed losses equal the first run's bitwise: one machine, one process."""
    write_lines(tmp_path / "data", n=64)
    whole = train(SMALL, tmp_path / "data", tmp_path / "whole.pt", fast(steps=40, save_every=10))
    first = train(SMALL, tmp_path / "data", tmp_path / "run.pt", fast(steps=20, save_every=10))
    assert first.step == 20 and read_torch_file(tmp_path / "run.pt.state", "state")["step"] == 20
    resumed = train(SMALL, tmp_path / "data", tmp_path / "run.pt", fast(steps=40, save_every=10))
    assert resumed.step == 40 and len(resumed.losses) == 40
    assert resumed.losses[:20] == first.losses
    # Per-step seeding: the resumed run draws what the uninterrupted one drew.
    assert np.allclose(resumed.losses, whole.losses, rtol=1e-4)
    a, b = torch.load(tmp_path / "run.pt", weights_only=True), torch.load(tmp_path / "whole.pt", weights_only=True)
    assert a["card"]["steps"] == 40
    assert all(torch.allclose(a["ema_state_dict"][k], b["ema_state_dict"][k], atol=1e-4) for k in a["ema_state_dict"])
    fresh = train(SMALL, tmp_path / "data", tmp_path / "run.pt", fast(steps=5, save_every=10, resume=False))
    assert fresh.step == 5 and len(fresh.losses) == 5


def test_resume_refuses_other_options(tmp_path):
    write_lines(tmp_path / "data", n=32)
    train(SMALL, tmp_path / "data", tmp_path / "run.pt", fast(steps=2))
    with pytest.raises(ValueError, match=r"run\.pt\.state: was trained with another model config \(base differ"):
        train(
            ModelConfig(base=16, groups=4, mults=(1, 2), time_dim=16),
            tmp_path / "data",
            tmp_path / "run.pt",
            fast(steps=4),
        )
    with pytest.raises(ValueError, match="was trained with --seed 0, not 1"):
        train(SMALL, tmp_path / "data", tmp_path / "run.pt", fast(steps=4, seed=1))
    (tmp_path / "run.pt.state").write_bytes(b"garbage")
    with pytest.raises(ValueError, match=r"run\.pt\.state: not a readable torch training state"):
        train(SMALL, tmp_path / "data", tmp_path / "run.pt", fast(steps=4))


@pytest.mark.parametrize(
    "changes, message",
    [
        (dict(steps=0), "steps must be >= 1, got 0"),
        (dict(lr=0.0), "lr must be > 0"),
        (dict(batch_size=0), "batch_size must be >= 1"),
        (dict(save_every=0), "save_every must be >= 1"),
        (dict(ema_decay=1.0), r"ema_decay must be in \[0, 1\), got 1.0"),
    ],
)
def test_bad_training_config(changes, message):
    with pytest.raises(ValueError, match=message):
        TrainConfig(**changes)


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (dict(training=fast(steps=2, device="tpu")), ValueError, "--device 'tpu'"),
        (dict(data_dir="missing"), FileNotFoundError, "missing does not exist"),
        (dict(config=ModelConfig(length=16)), ValueError, r"expects \(N, 7, 16\)"),
        (dict(out_path="."), ValueError, "is a folder"),
        (dict(out_path="data/dataset.json/p.pt"), ValueError, "data/dataset.json is a file, not a folder"),
        (dict(out_path="data/dataset.json/sub/p.pt"), ValueError, "data/dataset.json is a file, not a folder"),
    ],
)
def test_bad_training_input(tmp_path, kwargs, error, message):
    write_lines(tmp_path / "data", n=8)
    args = dict(config=SMALL, data_dir=tmp_path / "data", out_path=tmp_path / "p.pt", training=fast(steps=2))
    args.update({k: (tmp_path / v if k in ("data_dir", "out_path") else v) for k, v in kwargs.items()})
    with pytest.raises(error, match=message):
        train(**args)


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message for a machine without CUDA")
def test_cuda_requested_without_cuda(tmp_path):
    write_lines(tmp_path / "data", n=8)
    with pytest.raises(ValueError, match="--device cuda: CUDA is not available"):
        train(SMALL, tmp_path / "data", tmp_path / "p.pt", fast(steps=2, device="cuda"))


def cli(argv):
    parser = argparse.ArgumentParser()
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.run(args)


def test_cli_trains_and_writes_checkpoint_state_and_card(tmp_path, capsys):
    write_lines(tmp_path / "data", n=32)
    out = tmp_path / "ckpt" / "prior.pt"
    code = cli(
        [
            "train",
            str(tmp_path / "data"),
            "--out",
            str(out),
            "--steps",
            "3",
            "--batch-size",
            "8",
            "--base",
            "8",
            "--mults",
            "1,2",
            "--time-dim",
            "16",
            "-q",
        ]
    )
    assert code == 0
    assert out.exists() and out.with_name("prior.pt.state").exists() and out.with_suffix(".md").exists()
    assert "wrote" in capsys.readouterr().out
    card = out.with_suffix(".md").read_text()
    assert "--base 8 --mults 1,2 --time-dim 16" in card and "steps: 3" in card


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--mults", "1,x"], "--mults: expected comma-separated integers"),
        (["--base", "12"], "groups=8 must divide"),
        (["--steps", "0"], "steps must be >= 1"),
        (["--base", "0"], "base must be >= 1, got 0"),
    ],
)
def test_cli_bad_options_exit_2(tmp_path, capsys, argv, message):
    write_lines(tmp_path / "data", n=8)
    assert cli(["train", str(tmp_path / "data"), "--out", str(tmp_path / "p.pt"), "-q", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err


def test_cli_missing_data_exit_2(tmp_path, capsys):
    assert cli(["train", str(tmp_path / "nope"), "--out", str(tmp_path / "p.pt"), "-q"]) == 2
    assert "error: data set folder" in capsys.readouterr().err


def test_cli_out_under_a_file_is_refused_before_training(tmp_path, capsys):
    write_lines(tmp_path / "data", n=8)
    out = tmp_path / "data" / "dataset.json" / "p.pt"
    argv = ["train", str(tmp_path / "data"), "--out", str(out), "--steps", "2", "--batch-size", "4", "--base", "8"]
    assert cli([*argv, "--mults", "1,2", "-q"]) == 2
    assert capsys.readouterr().err == f"error: --out {out}: cannot write there ({out.parent} is a file, not a folder)\n"


def test_cli_write_error_during_training_is_one_line(tmp_path, capsys):
    write_lines(tmp_path / "data", n=8)
    out = tmp_path / "p.pt"
    out.with_name("p.pt.state").mkdir()  # the state file's place is taken: its save fails after training
    argv = ["train", str(tmp_path / "data"), "--out", str(out), "--steps", "1", "--batch-size", "4", "--fresh"]
    assert cli([*argv, "--base", "8", "--mults", "1,2", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "p.pt.state" in err and len(err.splitlines()) == 1


def test_cli_space_choices_are_their_names(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli(["train", str(tmp_path), "--space", "bogus"])
    err = capsys.readouterr().err
    assert "invalid choice: 'bogus'" in err and "polynomial" in err and "waypoint" in err and "Space." not in err


SCRIPT = """
import sys
from gpd_viz.diffusion import ModelConfig
from gpd_viz.diffusion.train import TrainConfig, train
train(ModelConfig(base=8, groups=4, mults=(1, 2), time_dim=16), sys.argv[1], sys.argv[2],
      TrainConfig(steps=int(sys.argv[3]), batch_size=16, lr=1e-3, save_every=5, quiet=True))
"""


def run_env():
    return dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))


@pytest.mark.slow
def test_torchrun_two_cpu_processes(tmp_path):
    write_lines(tmp_path / "data", n=64)
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(SCRIPT))
    out = tmp_path / "out" / "prior.pt"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "torch.distributed.run",
            "--standalone",
            "--nproc-per-node=2",
            str(script),
            str(tmp_path / "data"),
            str(out),
            "10",
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=run_env(),
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    checkpoint = torch.load(out, weights_only=True)
    assert checkpoint["card"]["world_size"] == 2 and checkpoint["card"]["steps"] == 10
    assert checkpoint["card"]["command"].startswith("torchrun --nproc-per-node=2 -m gpd_viz train")
    assert sorted(p.name for p in out.parent.iterdir()) == ["prior.md", "prior.pt", "prior.pt.state"]


@pytest.mark.slow
def test_killed_job_resumes_from_its_last_save(tmp_path):
    write_lines(tmp_path / "data", n=64)
    script = tmp_path / "run.py"
    script.write_text(textwrap.dedent(SCRIPT))
    out = tmp_path / "prior.pt"
    state = tmp_path / "prior.pt.state"
    job = subprocess.Popen(
        [sys.executable, str(script), str(tmp_path / "data"), str(out), "100000"],
        env=run_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while not state.exists() or read_torch_file(state, "state")["step"] < 10:
            assert time.monotonic() < deadline and job.poll() is None
            time.sleep(0.2)
    finally:
        job.send_signal(signal.SIGKILL)
        job.wait()
    saved = read_torch_file(state, "state")
    done = saved["step"]
    assert done % 5 == 0
    resumed = train(SMALL, tmp_path / "data", out, fast(steps=done + 10, save_every=5))
    assert resumed.step == done + 10 and len(resumed.losses) == done + 10
    assert resumed.losses[:done] == saved["losses"].tolist()


XARM6 = {"urdf": "xarm/xarm6_robot.urdf", "joints": [f"joint{i}" for i in range(1, 7)]}


def test_a_six_joint_data_set_trains_a_six_channel_prior_for_its_robot(tmp_path):
    """The channels come from the data, the card names the data's robot; a data set that names none is the
    Panda's, and one whose robot does not match its arrays is refused."""
    write_lines(tmp_path / "six", n=32, robot=XARM6)
    train(SMALL, tmp_path / "six", tmp_path / "six.pt", fast(steps=3))
    model, config, norm, card = load_checkpoint(tmp_path / "six.pt")
    assert (config.channels, norm.low.shape, card["robot"]) == (6, (6,), XARM6)
    assert "robot: `xarm/xarm6_robot.urdf`, joints joint1, joint2" in (tmp_path / "six.md").read_text()
    write_lines(tmp_path / "panda", n=32)
    train(SMALL, tmp_path / "panda", tmp_path / "panda.pt", fast(steps=3))
    assert load_checkpoint(tmp_path / "panda.pt")[3]["robot"]["joints"] == [f"panda_joint{i}" for i in range(1, 8)]
    write_lines(tmp_path / "wrong", n=32, robot=XARM6)
    five = {"config": {"families": ["lines"]}, "robot": {**XARM6, "joints": XARM6["joints"][:5]}}
    (tmp_path / "wrong" / "dataset.json").write_text(json.dumps(five))
    with pytest.raises(ValueError, match="dataset.json: robot must name the data's 6 joints"):
        train(SMALL, tmp_path / "wrong", tmp_path / "wrong.pt", fast(steps=3))
