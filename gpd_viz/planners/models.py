"""The diffusion planners' checkpoints: where they are, loaded once per path and device.

The defaults are the shipped checkpoints (package data, :mod:`gpd_viz.bundled`), or those of the folder that
``GPD_VIZ_CHECKPOINTS`` names, read when this module is first imported.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from ..bundled import checkpoints_dir
from ..diffusion.checkpoint import load_checkpoint
from ..diffusion.dataset import Normalisation
from ..diffusion.denoiser import Space, TemporalUNet
from ..diffusion.schedule import Schedule, cosine_schedule
from ..scene import RobotSetup
from .base import Options

CHECKPOINTS = checkpoints_dir()
DEFAULT_CHECKPOINTS = {
    Space.POLYNOMIAL: CHECKPOINTS / "gpd_panda.pt",
    Space.WAYPOINT: CHECKPOINTS / "waypoint_panda.pt",
}


def checkpoint_paths(polynomial: str | Path | None = None, waypoint: str | Path | None = None) -> dict[Space, Path]:
    """:attr:`Options.checkpoints` for command-line overrides: the defaults, with the given paths in their place."""
    given = {Space.POLYNOMIAL: polynomial, Space.WAYPOINT: waypoint}
    return {**DEFAULT_CHECKPOINTS, **{space: Path(path) for space, path in given.items() if path}}


@dataclass(frozen=True, kw_only=True)
class Model:
    net: TemporalUNet
    schedule: Schedule
    normalisation: Normalisation
    card: dict
    path: Path


@lru_cache(maxsize=8)
def _load_model(path: str, device: str) -> Model:
    net, config, norm, card = load_checkpoint(path, device)
    return Model(
        net=net, schedule=cosine_schedule(config.T, device=device), normalisation=norm, card=card, path=Path(path)
    )


def checkpoint_for(space: Space, options: Options = Options(), robot: RobotSetup | None = None) -> Path:
    """The checkpoint that ``options`` give for ``space``. The default follows a prepared robot: for the robot
    of card folder ``robots/NAME``, the shipped ``gpd_NAME.pt`` (``waypoint_NAME.pt``) when there is one."""
    path = Path((options.checkpoints or {}).get(space, DEFAULT_CHECKPOINTS[space]))
    if path == DEFAULT_CHECKPOINTS[space] and robot is not None and robot.card is not None:
        own = path.with_name(f"{path.stem.split('_')[0]}_{Path(robot.card).name}.pt")
        if own.exists():
            return own
    return path


def load_model(space: Space | str, options: Options = Options(), robot: RobotSetup | None = None) -> Model:
    """The checkpoint for ``space`` ("polynomial" or "waypoint") and ``robot`` (:func:`checkpoint_for`), loaded
    once per path and device."""
    space = Space.parse(space, "space")
    path = checkpoint_for(space, options, robot)
    if not path.exists():
        command = f"python -m gpd_viz train data/train --out {path}"
        command += " --space waypoint" if space == Space.WAYPOINT else ""
        raise FileNotFoundError(f"{path}: no {space} checkpoint; train one with `{command}`")
    model = _load_model(str(path), options.device)
    found = model.net.config.space
    if found != space:
        raise ValueError(f"{path}: the model is for the {found.value!r} space, expected {space.value!r}")
    return model
