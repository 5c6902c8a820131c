"""Train the prior: DDPM epsilon regression with AdamW and EMA weights, resumable, optionally data-parallel.

Each step draws a batch x_0 of normalised trajectories (B, 7, L), steps t ~ U{0..T-1}
and noise eps ~ N(0, I), and minimises

    L = mean over interior positions 1..L-2 of (eps_theta(x_t, t) - eps)^2,
    x_t = q_sample(x_0, t, eps) with x_t[..., 0] = x_0[..., 0] and x_t[..., -1] = x_0[..., -1].

The ends are replaced by the clean start and goal because that is what the sampler
feeds the model (it inpaints them at every step); their epsilon is never used, so
they are left out of the loss.

Every ``save_every`` steps rank 0 writes the shipped checkpoint ``out`` (EMA weights)
and ``out.state`` (model, EMA, optimiser, step, loss history, seed) for resuming; a
killed job loses at most ``save_every`` steps. The batch and noise of step k come from
a generator seeded by (seed, rank, k), so the RNG state is a function of the step and
a resumed run draws exactly what the uninterrupted one would have.

Under ``torchrun`` (WORLD_SIZE > 1) the model is wrapped in DistributedDataParallel
(nccl on CUDA, gloo on CPU); ``batch_size`` is per process.
"""

from __future__ import annotations

import argparse
import copy
import datetime
import os
import shlex
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

from ..exit_codes import EXIT_OK, EXIT_USAGE
from ..writable import check_writable
from .checkpoint import TRAIN_STATE_FORMAT, atomic_save, read_torch_file, save_checkpoint, write_model_card
from .dataset import Normalisation, load_dataset
from .denoiser import ModelConfig, Space, TemporalUNet, default_config, parameter_count
from .schedule import cosine_schedule

LOSS_WINDOW = 100  # steps averaged for the progress bar and the card's final loss


@dataclass(frozen=True, kw_only=True)
class TrainConfig:
    """How to train; the network's shape is a :class:`~gpd_viz.diffusion.denoiser.ModelConfig`.

    - ``steps``: total optimiser steps, those of earlier runs included when resuming.
    - ``batch_size``: trajectories per step, per process.
    - ``lr``: AdamW learning rate; a resumed run takes the new value.
    - ``weight_decay``: AdamW weight decay.
    - ``ema_decay``: decay of the EMA weights the checkpoint ships, in [0, 1).
    - ``device``: ``"auto"`` (CUDA when available), ``"cpu"``, ``"cuda"`` or ``"cuda:N"``.
    - ``seed``: the initial weights and, with the rank and step, every batch; a resume must keep it.
    - ``save_every``: steps between writes of the checkpoint and its state.
    - ``limit``: train on the first ``limit`` trajectories of the data set only (None: all of them).
    - ``resume``: continue from ``OUT.state`` when it exists (False: start from step 0).
    - ``quiet``: no progress bar.
    """

    steps: int = 100_000
    batch_size: int = 256
    lr: float = 3e-4
    weight_decay: float = 1e-4
    ema_decay: float = 0.995
    device: str = "auto"
    seed: int = 0
    save_every: int = 1000
    limit: int | None = None
    resume: bool = True
    quiet: bool = False

    def __post_init__(self) -> None:
        for name in ("steps", "batch_size", "save_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if not 0 <= self.ema_decay < 1:
            raise ValueError(f"ema_decay must be in [0, 1), got {self.ema_decay}")


@dataclass(frozen=True)
class TrainResult:
    checkpoint: Path
    card: Path | None  # the model card (rank 0 only)
    step: int  # steps done in total, including those before a resume
    losses: list[float]  # per-step training loss of rank 0, from step 0
    seconds: float  # wall time of this run (not of earlier runs)


@dataclass
class _State:
    """What a training state file holds: the weights, the optimiser and the progress so far."""

    model: TemporalUNet
    ema: TemporalUNet
    optimiser: torch.optim.Optimizer
    normalisation: Normalisation
    step: int = 0
    losses: list[float] = field(default_factory=list)
    seconds_before: float = 0.0  # wall time of earlier runs


def train(
    config: ModelConfig, data_dir: str | Path, out_path: str | Path, training: TrainConfig = TrainConfig()
) -> TrainResult:
    """Train to ``training.steps`` total steps, resuming from ``out_path``.state when it exists and
    ``training.resume``."""
    out_path = Path(out_path)
    if out_path.is_dir():
        raise ValueError(f"out {out_path} is a folder; give a file name such as {out_path / 'prior.pt'}")
    data = load_dataset(data_dir, config.space, training.limit)
    config = replace(config, channels=data.x.shape[1])  # one channel per joint of the data's robot
    if data.x.shape[1:] != (config.channels, config.length):
        raise ValueError(
            f"{data_dir}: the {config.space} data are (N, {data.x.shape[1]}, {data.x.shape[2]}) "
            f"but the model config expects (N, {config.channels}, {config.length})"
        )
    rank, world, owns_group = _init_distributed(training.device)
    try:
        if rank == 0:  # the one process that writes
            check_writable(out_path, "--out", example="prior.pt")  # not after save_every steps
        dev = resolve_device(training.device, rank if world > 1 else None)
        state = _start(config, training, data, _state_path(out_path), dev)
        started, first_step = time.perf_counter(), state.step

        def save() -> None:
            if rank == 0:
                seconds = state.seconds_before + time.perf_counter() - started
                card = _card(data, config, training, state, world, seconds, str(dev), out_path)
                _save(out_path, config, training, state, seconds, card)

        _run_steps(config, training, state, data, dev, rank, world, save)
        if state.step == first_step:  # resumed a finished run: write the outputs anyway
            save()
        card = write_model_card(out_path) if rank == 0 else None
        return TrainResult(out_path, card, state.step, state.losses, time.perf_counter() - started)
    finally:
        if owns_group:
            dist.destroy_process_group()


def _state_path(out_path: Path) -> Path:
    return out_path.with_name(out_path.name + ".state")


def _start(config: ModelConfig, training: TrainConfig, data, state_path: Path, dev: torch.device) -> _State:
    """A new model, EMA and optimiser, or those of ``state_path`` when resuming."""
    with torch.random.fork_rng(devices=[]):  # deterministic init without touching the caller's RNG
        torch.manual_seed(training.seed)
        model = TemporalUNet(config)
    model.to(dev)
    ema = copy.deepcopy(model).requires_grad_(False)
    optimiser = torch.optim.AdamW(model.parameters(), lr=training.lr, weight_decay=training.weight_decay)
    state = _State(model, ema, optimiser, Normalisation.fit(data.x))
    if training.resume and state_path.exists():
        _load_state(state_path, config, training.seed, state)
    for group in optimiser.param_groups:  # a resumed run may change the learning rate
        group["lr"] = training.lr
    return state


def _run_steps(config, training: TrainConfig, state: _State, data, dev, rank: int, world: int, save) -> None:
    """Step from ``state.step`` to ``training.steps``, calling ``save`` every ``training.save_every`` steps
    and at the end."""
    schedule = cosine_schedule(config.T, device=dev)
    x = state.normalisation.normalise(data.x).to(dev)  # (N, 7, L) in [-1, 1]
    model = state.model
    net = DistributedDataParallel(model, device_ids=[dev.index] if dev.type == "cuda" else None) if world > 1 else model
    generator = torch.Generator(device=dev)
    bar = _progress(training.steps, state.step, training.quiet or rank != 0)
    while state.step < training.steps:
        generator.manual_seed(_step_seed(training.seed, rank, state.step))
        loss = _train_step(net, schedule, x, training.batch_size, generator, state.optimiser)
        _update_ema(state.ema, model, training.ema_decay, state.step)
        state.losses.append(loss)
        state.step += 1
        bar.update(1)
        if state.step % 10 == 0 or state.step == training.steps:
            bar.set_postfix(loss=f"{np.mean(state.losses[-LOSS_WINDOW:]):.4f}", refresh=False)
        if state.step % training.save_every == 0 or state.step == training.steps:
            save()
    bar.close()


def _save(out_path: Path, config: ModelConfig, training: TrainConfig, state: _State, seconds: float, card) -> None:
    """The shipped checkpoint (EMA weights) and the state to resume from."""
    save_checkpoint(out_path, state.ema.state_dict(), config, state.normalisation, card)
    atomic_save(
        {
            "format": TRAIN_STATE_FORMAT,
            "config": config.to_dict(),
            "seed": training.seed,
            "step": state.step,
            "model": state.model.state_dict(),
            "ema": state.ema.state_dict(),
            "optimiser": state.optimiser.state_dict(),
            "normalisation": state.normalisation.to_dict(),
            "seconds": seconds,
            "losses": torch.tensor(state.losses, dtype=torch.float64),
        },  # float64: exact on resume
        _state_path(out_path),
    )


def _train_step(
    net, schedule, x: torch.Tensor, batch_size: int, generator: torch.Generator, optimiser: torch.optim.Optimizer
) -> float:
    dev = x.device
    idx = torch.randint(x.shape[0], (batch_size,), generator=generator, device=dev)
    x0 = x[idx]  # (B, 7, L)
    t = torch.randint(schedule.steps, (batch_size,), generator=generator, device=dev)  # (B,)
    noise = torch.randn(x0.shape, generator=generator, device=dev)
    x_t = schedule.q_sample(x0, t, noise)
    x_t[..., 0], x_t[..., -1] = x0[..., 0], x0[..., -1]  # the sampler's inpainted ends
    eps = net(x_t, t)
    loss = torch.mean((eps[..., 1:-1] - noise[..., 1:-1]) ** 2)
    optimiser.zero_grad(set_to_none=True)
    loss.backward()
    optimiser.step()
    return loss.item()


@torch.no_grad()
def _update_ema(ema: torch.nn.Module, model: torch.nn.Module, decay: float, step: int) -> None:
    """ema <- d ema + (1 - d) model with d = min(decay, (1 + k) / (10 + k)): early steps follow the model."""
    d = min(decay, (1 + step) / (10 + step))
    for e, p in zip(ema.parameters(), model.parameters()):
        e.lerp_(p, 1 - d)


def _step_seed(seed: int, rank: int, step: int) -> int:
    return int(np.random.SeedSequence([seed, rank, step]).generate_state(1)[0])


def _load_state(path: Path, config: ModelConfig, seed: int, state: _State) -> None:
    saved = read_torch_file(path, "training state")
    if saved.get("format") != TRAIN_STATE_FORMAT:
        raise ValueError(f"{path}: wrong format tag {saved.get('format')!r}, expected {TRAIN_STATE_FORMAT!r}")
    differ = sorted(k for k, v in config.to_dict().items() if saved["config"].get(k) != v)
    if differ:
        raise ValueError(
            f"{path}: was trained with another model config ({', '.join(differ)} differ: "
            f"{ {k: saved['config'].get(k) for k in differ} }); use the same options, "
            f"another --out, or --fresh to start over"
        )
    if saved["seed"] != seed:
        raise ValueError(
            f"{path}: was trained with --seed {saved['seed']}, not {seed}; use the same seed or --fresh to start over"
        )
    state.model.load_state_dict(saved["model"])
    state.ema.load_state_dict(saved["ema"])
    state.optimiser.load_state_dict(saved["optimiser"])
    state.normalisation = Normalisation.from_dict(saved["normalisation"])
    state.step = int(saved["step"])
    state.losses = saved["losses"].tolist()
    state.seconds_before = float(saved.get("seconds", 0.0))


def _init_distributed(device: str) -> tuple[int, int, bool]:
    """(rank, world size, whether we created the process group) from torchrun's environment."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1, False
    if dist.is_initialized():
        return dist.get_rank(), dist.get_world_size(), False
    cuda = device != "cpu" and torch.cuda.is_available()
    dist.init_process_group("nccl" if cuda else "gloo")
    return dist.get_rank(), dist.get_world_size(), True


def resolve_device(device: str, rank: int | None) -> torch.device:
    """ "auto" is CUDA when available; under DDP each process takes the GPU of its LOCAL_RANK."""
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(device)
    except RuntimeError:
        raise ValueError(f"--device {device!r}: expected auto, cpu, cuda or cuda:N") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"--device {device}: CUDA is not available here")
        if rank is not None:
            dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", rank)))
            torch.cuda.set_device(dev)  # nccl uses the current device
        elif dev.index is None:
            dev = torch.device("cuda", torch.cuda.current_device())
    return dev


def _progress(total: int, initial: int, disable: bool):
    from tqdm import tqdm

    return tqdm(
        total=total,
        initial=initial,
        desc="train",
        unit="step",
        disable=disable or None,
        file=sys.stderr,
        dynamic_ncols=True,
    )


def _card(data, config, training: TrainConfig, state: _State, world, seconds, device, out_path) -> dict:
    epochs = state.step * training.batch_size * world / max(int(data.x.shape[0]), 1)
    return {
        "train_seconds": seconds,  # all runs of a resumed training together
        "epoch_seconds": seconds / epochs if epochs else None,
        "device": device,
        "data": {
            "trajectories": int(data.x.shape[0]),
            "scenes": data.scenes,
            "families": data.families,
            "path": data.path,
        },
        "steps": state.step,
        "final_loss": float(np.mean(state.losses[-LOSS_WINDOW:])),
        "date": datetime.date.today().isoformat(),
        "space": config.space,
        "parameters": parameter_count(state.model),
        "batch_size": training.batch_size,
        "lr": training.lr,
        "seed": training.seed,
        "ema_decay": training.ema_decay,
        "world_size": world,
        "command": _command(config, training, data.path, out_path, world),
        "robot": data.robot,
    }


def _command(config: ModelConfig, training: TrainConfig, data_path, out_path, world: int) -> str:
    """The command line that reproduces this run."""
    launcher = ["torchrun", f"--nproc-per-node={world}", "-m", "gpd_viz"] if world > 1 else ["python", "-m", "gpd_viz"]
    args = [
        *launcher,
        "train",
        str(data_path),
        "--out",
        str(out_path),
        "--space",
        config.space,
        "--steps",
        str(training.steps),
        "--batch-size",
        str(training.batch_size),
        "--lr",
        str(training.lr),
        "--seed",
        str(training.seed),
        "--save-every",
        str(training.save_every),
        *(["--limit", str(training.limit)] if training.limit is not None else []),
        "--base",
        str(config.base),
        "--mults",
        ",".join(map(str, config.mults)),
        "--time-dim",
        str(config.time_dim),
        "--kernel-size",
        str(config.kernel_size),
        "--diffusion-steps",
        str(config.T),
    ]
    return shlex.join(args)


# ----------------------------------------------------------------------------- command line


def register(commands) -> None:
    """Add ``train`` to an argparse subparsers object (``python -m gpd_viz train ...``)."""
    p = commands.add_parser(
        "train",
        help="train the diffusion prior on a generated data set",
        description="Train the DDPM prior (temporal UNet, EMA weights) on the shards of a data set folder. "
        "Writes OUT (the checkpoint), OUT.state (for resuming: run the same command again) "
        "and a model card OUT with .md. Data-parallel under torchrun.",
    )
    p.add_argument("data", metavar="DATA_DIR", help="folder with dataset.json and shard_*.npz")
    p.add_argument("--out", help="checkpoint file to write (default checkpoints/prior_SPACE.pt)")
    p.add_argument(
        "--space",
        choices=[str(s) for s in Space],
        default="polynomial",
        help="polynomial: 8 control points (GPD); waypoint: 50 waypoints (MPD-style baseline)",
    )
    p.add_argument("--steps", type=int, default=100_000, help="total training steps")
    p.add_argument("--batch-size", type=int, default=256, help="per process")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--device", default="auto", help="auto (CUDA if available), cpu, cuda or cuda:N")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-every", type=int, default=1000, help="steps between checkpoints")
    p.add_argument("--limit", type=int, help="train on the first N trajectories only (default: all)")
    p.add_argument("--base", type=int, help="UNet width of the first level (default 16)")
    p.add_argument("--mults", help="comma-separated width multipliers per level (default 1,2,4)")
    p.add_argument("--time-dim", type=int, help="timestep embedding size (default 32)")
    p.add_argument("--kernel-size", type=int, help="Conv1d kernel (default: 3 polynomial, 5 waypoint)")
    p.add_argument("--diffusion-steps", type=int, help="DDPM steps T (default 64)")
    p.add_argument("--fresh", action="store_true", help="ignore OUT.state and start from step 0")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(run=_run)


def config_from_args(args: argparse.Namespace) -> ModelConfig:
    overrides = {
        name: value
        for name, value in (
            ("base", args.base),
            ("time_dim", args.time_dim),
            ("kernel_size", args.kernel_size),
            ("T", args.diffusion_steps),
        )
        if value is not None
    }
    if args.mults is not None:
        try:
            overrides["mults"] = tuple(int(m) for m in args.mults.split(","))
        except ValueError:
            raise ValueError(f"--mults: expected comma-separated integers such as 1,2,4, got {args.mults!r}") from None
    return replace(default_config(args.space), **overrides)


def _run(args: argparse.Namespace) -> int:
    try:
        out = args.out or f"checkpoints/prior_{args.space}.pt"
        training = TrainConfig(
            steps=args.steps,
            batch_size=args.batch_size,
            lr=args.lr,
            device=args.device,
            seed=args.seed,
            save_every=args.save_every,
            limit=args.limit,
            resume=not args.fresh,
            quiet=args.quiet,
        )
        result = train(config_from_args(args), args.data, out, training)
    except (ValueError, OSError) as e:  # OSError: e.g. the disk filling up during training
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    if result.card is not None:
        print(
            f"wrote {result.checkpoint} (step {result.step}, loss {np.mean(result.losses[-LOSS_WINDOW:]):.4f}) "
            f"and {result.card}"
        )
    return EXIT_OK
