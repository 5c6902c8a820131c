"""The shipped prior: one torch file that ``torch.load(path, weights_only=True)`` can read.

    {"format": "gpd_viz.checkpoint/1",
     "config": ModelConfig.to_dict(),
     "ema_state_dict": {name: tensor},
     "normalisation": Normalisation.to_dict(),
     "card": {"data": {"trajectories", "scenes", "families", "path"}, "steps", "final_loss",
              "date", "space", "parameters", "command", "robot": {"urdf", "joints"}, ...}}

``card["robot"]`` names the robot the prior was trained for, its URDF and its joints in the model's channel
order; a card without it is the Panda's (:data:`~gpd_viz.robot.PANDA_RECORD`), as every checkpoint was
before robots were named.

Only tensors, lists, dicts, str, int, float and bool, so loading runs no pickled code.
"""

from __future__ import annotations

import os
from enum import Enum
from pathlib import Path

import torch

from ..robot import PANDA_RECORD
from .dataset import Normalisation
from .denoiser import ModelConfig, TemporalUNet

FORMAT = "gpd_viz.checkpoint/1"
TRAIN_STATE_FORMAT = "gpd_viz.train_state/1"  # the resumable .state file written by training


def save_checkpoint(
    path: str | Path,
    ema_state_dict: dict[str, torch.Tensor],
    config: ModelConfig,
    normalisation: Normalisation,
    card: dict,
) -> Path:
    """Write the checkpoint atomically (a killed job never leaves half a file at ``path``)."""
    checkpoint = {
        "format": FORMAT,
        "config": config.to_dict(),
        "ema_state_dict": {k: v.detach().cpu() for k, v in ema_state_dict.items()},
        "normalisation": normalisation.to_dict(),
        "card": _plain(card),
    }
    return atomic_save(checkpoint, path)


def _plain(value):
    """``value`` with enums (Space: str subclasses, which weights_only loading refuses) as their strings."""
    if isinstance(value, dict):
        return {_plain(k): _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value.value if isinstance(value, Enum) else value


def atomic_save(obj: dict, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)
    return path


def read_torch_file(path: str | Path, what: str) -> dict:
    """torch.load(weights_only=True) with errors that name the file; ``what`` names the kind of file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} not found")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises RuntimeError, UnpicklingError, EOFError, ... for damaged files
        raise ValueError(
            f"{path}: not a readable torch {what} (corrupt, truncated or not a torch file: "
            f"{str(e).splitlines()[0] if str(e) else type(e).__name__})"
        ) from None
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: not a gpd_viz {what} (holds a {type(obj).__name__}, not a dict)")
    return obj


def read_checkpoint(path: str | Path) -> dict:
    """The raw checkpoint dict, with its format tag and keys checked."""
    obj = read_torch_file(path, "checkpoint")
    tag = obj.get("format")
    if tag == TRAIN_STATE_FORMAT:
        raise ValueError(
            f"{path}: this is a training state (for resuming), not a checkpoint; load the checkpoint written beside it"
        )
    if tag != FORMAT:
        raise ValueError(f"{path}: wrong format tag {tag!r}, expected {FORMAT!r}")
    missing = [k for k in ("config", "ema_state_dict", "normalisation", "card") if k not in obj]
    if missing:
        raise ValueError(f"{path}: checkpoint lacks {missing}")
    return obj


def load_checkpoint(
    path: str | Path, device: torch.device | str = "cpu", expected_space: str | None = None
) -> tuple[TemporalUNet, ModelConfig, Normalisation, dict]:
    """(model in eval mode with the EMA weights on ``device``, config, normalisation, card)."""
    obj = read_checkpoint(path)
    try:
        config = ModelConfig.from_dict(obj["config"])
        normalisation = Normalisation.from_dict(obj["normalisation"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: {e}") from None
    if expected_space is not None and config.space != expected_space:
        raise ValueError(f"{path}: the model is for the {config.space.value!r} space, expected {str(expected_space)!r}")
    if normalisation.low.shape != (config.channels,):
        raise ValueError(
            f"{path}: normalisation has {normalisation.low.shape[0]} joints, config has channels={config.channels}"
        )
    if not isinstance(obj["card"], dict):
        raise ValueError(f"{path}: card must be a dict, got {type(obj['card']).__name__}")
    card = {**obj["card"], "robot": _robot(path, obj["card"].get("robot", PANDA_RECORD), config.channels)}
    model = TemporalUNet(config)
    _check_weights(path, model, obj["ema_state_dict"])
    model.load_state_dict(obj["ema_state_dict"])
    return model.to(device).eval(), config, normalisation.to(device), card


def _robot(path, robot, channels: int) -> dict:
    """The card's robot record, checked: a URDF name and one joint name per channel."""
    joints = robot.get("joints") if isinstance(robot, dict) else None
    if not isinstance(joints, list) or not all(isinstance(j, str) for j in joints):
        raise ValueError(f"{path}: card.robot must be {{'urdf': str, 'joints': [joint names]}}, got {robot!r}")
    if len(joints) != channels:
        raise ValueError(f"{path}: card.robot has {len(joints)} joints, the model has {channels} channels")
    return {"urdf": str(robot.get("urdf", "?")), "joints": joints}


def _check_weights(path, model: TemporalUNet, state: object) -> None:
    """Say which weights do not fit the config, rather than load_state_dict's wall of text."""
    if not isinstance(state, dict):
        raise ValueError(f"{path}: ema_state_dict must map weight names to tensors, got {type(state).__name__}")
    odd = [f"{k} ({type(v).__name__})" for k, v in state.items() if not isinstance(v, torch.Tensor)]
    if odd:
        more = f" and {len(odd) - 3} more" if len(odd) > 3 else ""
        raise ValueError(
            f"{path}: ema_state_dict must map weight names to tensors; not tensors: " + ", ".join(odd[:3]) + more
        )
    expected = model.state_dict()
    problems = [f"missing {k}" for k in expected if k not in state]
    problems += [f"unexpected {k}" for k in state if k not in expected]
    problems += [
        f"{k} has shape {tuple(state[k].shape)} in the file, {tuple(v.shape)} for the config"
        for k, v in expected.items()
        if k in state and state[k].shape != v.shape
    ]
    if problems:
        more = f" (and {len(problems) - 3} more)" if len(problems) > 3 else ""
        raise ValueError(
            f"{path}: config {model.config.to_dict()} does not match the weights: " + "; ".join(problems[:3]) + more
        )


def write_model_card(checkpoint_path: str | Path) -> Path:
    """Write ``<name>.md`` beside the checkpoint: data, training, architecture, how to reproduce."""
    checkpoint_path = Path(checkpoint_path)
    obj = read_checkpoint(checkpoint_path)
    config, card = obj["config"], obj["card"]
    data = card.get("data", {})
    robot = card.get("robot", PANDA_RECORD)
    widths = [config["base"] * m for m in config["mults"]]
    lines = [
        f"# {checkpoint_path.name}: GPD prior ({card.get('space', config['space'])} space)",
        "",
        f"DDPM prior over `{robot['urdf']}` trajectories for Guided Polynomial Diffusion "
        "(`gpd_viz.diffusion`). Load it with `gpd_viz.diffusion.load_checkpoint`.",
        "",
        f"- robot: `{robot['urdf']}`, joints {', '.join(robot['joints'])} (the model's channels, in order)",
        "",
        "## Data",
        "",
        f"- trajectories: {data.get('trajectories', '?')}",
        f"- scenes: {data.get('scenes', '?')}",
        f"- families: {_families(data.get('families', [])) or '?'}",
        f"- data set: `{data.get('path', '?')}`",
        "",
        "## Training",
        "",
        f"- steps: {card.get('steps', '?')}",
        f"- final loss (mean epsilon MSE over the last steps): {_fmt(card.get('final_loss'))}",
        f"- batch size: {card.get('batch_size', '?')} per process x {card.get('world_size', 1)} process(es), "
        f"lr {card.get('lr', '?')} (AdamW), EMA decay {card.get('ema_decay', '?')}",
        f"- training time: {_fmt(card.get('train_seconds'))} s on {card.get('device', '?')}, "
        f"{_fmt(card.get('epoch_seconds'))} s per epoch (one pass over the trajectories)",
        f"- date: {card.get('date', '?')}",
        "",
        "## Architecture",
        "",
        f"- Diffuser-style temporal UNet: {config['channels']} channels x {config['length']} positions, "
        f"level widths {widths} (base {config['base']} x mults {config['mults']}), "
        f"2 residual blocks per level + 2 in the middle, Conv1d kernel {config['kernel_size']}, "
        f"GroupNorm({config['groups']}), Mish, sinusoidal time embedding of size {config['time_dim']}",
        f"- parameters: {card.get('parameters', '?')}",
        f"- DDPM: T = {config['T']}, {config['schedule']} schedule, epsilon prediction",
        f"- normalisation: per-joint min/max to [-1, 1] ({obj['normalisation'].get('kind')})",
        "",
        "## Reproduce",
        "",
        "```",
        card.get("command", "(command not recorded)"),
        "```",
        "",
    ]
    out = checkpoint_path.with_suffix(".md")
    out.write_text("\n".join(lines))
    return out


def _fmt(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value if value is not None else "?")


def _families(names: list[str]) -> str:
    """The data set's scene mix: each family once, with its share of the scenes where they differ."""
    counts = {name: names.count(name) for name in dict.fromkeys(names)}
    if len(set(counts.values())) <= 1:
        return ", ".join(counts)
    return ", ".join(f"{name} {count}/{len(names)}" for name, count in counts.items()) + " (shares of the scenes)"
