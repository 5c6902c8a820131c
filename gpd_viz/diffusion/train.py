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
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel

from ..exit_codes import EXIT_OK, EXIT_USAGE
from .checkpoint import TRAIN_STATE_FORMAT, atomic_save, read_torch_file, save_checkpoint, write_model_card
from .dataset import Normalisation, load_dataset
from .denoiser import SPACES, ModelConfig, TemporalUNet, default_config, parameter_count
from .schedule import cosine_schedule

LOSS_WINDOW = 100  # steps averaged for the progress bar and the card's final loss


@dataclass(frozen=True)
class TrainResult:
    checkpoint: Path
    card: Path | None  # the model card (rank 0 only)
    step: int  # steps done in total, including those before a resume
    losses: list[float]  # per-step training loss of rank 0, from step 0
    seconds: float  # wall time of this run (not of earlier runs)


def train(
    config: ModelConfig,
    data_dir: str | Path,
    out_path: str | Path,
    steps: int = 100_000,
    batch_size: int = 256,
    lr: float = 3e-4,
    device: str = "auto",
    seed: int = 0,
    save_every: int = 1000,
    ema_decay: float = 0.995,
    weight_decay: float = 1e-4,
    resume: bool = True,
    quiet: bool = False,
) -> TrainResult:
    """Train to ``steps`` total steps, resuming from ``out_path``.state when it exists and ``resume``."""
    for name, value, low in (("steps", steps, 1), ("batch_size", batch_size, 1), ("save_every", save_every, 1)):
        if value < low:
            raise ValueError(f"{name} must be >= {low}, got {value}")
    if not lr > 0:
        raise ValueError(f"lr must be > 0, got {lr}")
    if not 0 <= ema_decay < 1:
        raise ValueError(f"ema_decay must be in [0, 1), got {ema_decay}")
    out_path = Path(out_path)
    if out_path.is_dir():
        raise ValueError(f"out {out_path} is a folder; give a file name such as {out_path / 'prior.pt'}")
    state_path = out_path.with_name(out_path.name + ".state")

    data = load_dataset(data_dir, config.space)
    if data.x.shape[1:] != (config.channels, config.length):
        raise ValueError(
            f"{data_dir}: the {config.space} data are (N, {data.x.shape[1]}, {data.x.shape[2]}) "
            f"but the model config expects (N, {config.channels}, {config.length})"
        )
    rank, world, owns_group = _init_distributed(device)
    try:
        dev = _device(device, rank if world > 1 else None)
        schedule = cosine_schedule(config.T, device=dev)
        with torch.random.fork_rng(devices=[]):  # deterministic init without touching the caller's RNG
            torch.manual_seed(seed)
            model = TemporalUNet(config)
        model.to(dev)
        ema = copy.deepcopy(model).requires_grad_(False)
        optimiser = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
        normalisation, step, losses, seconds_before = Normalisation.fit(data.x), 0, [], 0.0
        if resume and state_path.exists():
            normalisation, step, losses, seconds_before = _load_state(state_path, config, seed, model, ema, optimiser)
        for group in optimiser.param_groups:  # a resumed run may change the learning rate
            group["lr"] = lr
        x = normalisation.normalise(data.x).to(dev)  # (N, 7, L) in [-1, 1]
        net = (
            DistributedDataParallel(model, device_ids=[dev.index] if dev.type == "cuda" else None)
            if world > 1
            else model
        )

        def save():
            if rank != 0:
                return
            seconds = seconds_before + time.perf_counter() - started
            card = _card(
                data,
                config,
                model,
                step,
                losses,
                batch_size,
                lr,
                seed,
                ema_decay,
                world,
                _command(config, data.path, out_path, steps, batch_size, lr, seed, save_every, world),
                seconds,
                str(dev),
            )
            save_checkpoint(out_path, ema.state_dict(), config, normalisation, card)
            atomic_save(
                {
                    "format": TRAIN_STATE_FORMAT,
                    "config": config.to_dict(),
                    "seed": seed,
                    "step": step,
                    "model": model.state_dict(),
                    "ema": ema.state_dict(),
                    "optimiser": optimiser.state_dict(),
                    "normalisation": normalisation.to_dict(),
                    "seconds": seconds,
                    "losses": torch.tensor(losses, dtype=torch.float64),
                },  # float64: exact on resume
                state_path,
            )

        generator = torch.Generator(device=dev)
        started, first_step = time.perf_counter(), step
        bar = _progress(steps, step, quiet or rank != 0)
        while step < steps:
            generator.manual_seed(_step_seed(seed, rank, step))
            loss = _train_step(net, schedule, x, batch_size, generator, optimiser)
            _update_ema(ema, model, ema_decay, step)
            losses.append(loss)
            step += 1
            bar.update(1)
            if step % 10 == 0 or step == steps:
                bar.set_postfix(loss=f"{np.mean(losses[-LOSS_WINDOW:]):.4f}", refresh=False)
            if step % save_every == 0 or step == steps:
                save()
        if step == first_step:  # resumed a finished run: write the outputs anyway
            save()
        bar.close()
        card = write_model_card(out_path) if rank == 0 else None
        return TrainResult(out_path, card, step, losses, time.perf_counter() - started)
    finally:
        if owns_group:
            dist.destroy_process_group()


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


def _load_state(path: Path, config: ModelConfig, seed: int, model, ema, optimiser):
    state = read_torch_file(path, "training state")
    if state.get("format") != TRAIN_STATE_FORMAT:
        raise ValueError(f"{path}: wrong format tag {state.get('format')!r}, expected {TRAIN_STATE_FORMAT!r}")
    differ = sorted(k for k, v in config.to_dict().items() if state["config"].get(k) != v)
    if differ:
        raise ValueError(
            f"{path}: was trained with another model config ({', '.join(differ)} differ: "
            f"{ {k: state['config'].get(k) for k in differ} }); use the same options, "
            f"another --out, or --fresh to start over"
        )
    if state["seed"] != seed:
        raise ValueError(
            f"{path}: was trained with --seed {state['seed']}, not {seed}; use the same seed or --fresh to start over"
        )
    model.load_state_dict(state["model"])
    ema.load_state_dict(state["ema"])
    optimiser.load_state_dict(state["optimiser"])
    return (
        Normalisation.from_dict(state["normalisation"]),
        int(state["step"]),
        state["losses"].tolist(),
        float(state.get("seconds", 0.0)),
    )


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


def _device(device: str, rank: int | None) -> torch.device:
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


def _card(data, config, model, step, losses, batch_size, lr, seed, ema_decay, world, command, seconds, device) -> dict:
    epochs = step * batch_size * world / max(int(data.x.shape[0]), 1)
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
        "steps": step,
        "final_loss": float(np.mean(losses[-LOSS_WINDOW:])),
        "date": datetime.date.today().isoformat(),
        "space": config.space,
        "parameters": parameter_count(model),
        "batch_size": batch_size,
        "lr": lr,
        "seed": seed,
        "ema_decay": ema_decay,
        "world_size": world,
        "command": command,
    }


def _command(config, data_path, out_path, steps, batch_size, lr, seed, save_every, world) -> str:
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
        str(steps),
        "--batch-size",
        str(batch_size),
        "--lr",
        str(lr),
        "--seed",
        str(seed),
        "--save-every",
        str(save_every),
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
        choices=list(SPACES),
        default="polynomial",
        help="polynomial: 8 control points (GPD); waypoint: 50 waypoints (MPD-style baseline)",
    )
    p.add_argument("--steps", type=int, default=100_000, help="total training steps")
    p.add_argument("--batch-size", type=int, default=256, help="per process")
    p.add_argument("--lr", type=float, default=3e-4)
    p.add_argument("--device", default="auto", help="auto (CUDA if available), cpu, cuda or cuda:N")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--save-every", type=int, default=1000, help="steps between checkpoints")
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
        result = train(
            config_from_args(args),
            args.data,
            out,
            steps=args.steps,
            batch_size=args.batch_size,
            lr=args.lr,
            device=args.device,
            seed=args.seed,
            save_every=args.save_every,
            resume=not args.fresh,
            quiet=args.quiet,
        )
    except (ValueError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    if result.card is not None:
        print(
            f"wrote {result.checkpoint} (step {result.step}, loss {np.mean(result.losses[-LOSS_WINDOW:]):.4f}) "
            f"and {result.card}"
        )
    return EXIT_OK
