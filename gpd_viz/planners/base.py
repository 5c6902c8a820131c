"""What every planner shares: its options, its result and the interface it implements."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..clock import Clock
from ..diffusion.denoiser import Space
from ..stitching import StitchResult

if TYPE_CHECKING:
    from .context import Context


@dataclass(frozen=True)
class Options:
    samples: int = 32  # per guide
    seed: int = 0
    scale: float = 1.0  # multiplies every guide's scale
    steps: int | None = None  # diffusion steps; fewer than the model's T respace its schedule
    late_updates: int = 1  # guidance steps per denoising step in the schedule's last quarter
    refine_steps: int = 32  # noise-free guidance steps on the final samples
    rrt_time: float = 2.0  # s, for rrt-connect
    stitch_time: float = 5.0  # s, bound on the whole stitching
    smooth: bool = True  # replace a stitched path by the lowest-degree free polynomial near it
    gaussian_samples: int = 1000  # for gs
    gaussian_std: float = 0.3  # rad, noise on gs's interior control points
    checkpoints: dict[Space, Path] | None = None  # space -> checkpoint; defaults to DEFAULT_CHECKPOINTS
    device: str = "cpu"
    clock: Clock = Clock.WALL  # what rrt_time, stitch_time and the plans' times count (a string is parsed)

    def __post_init__(self) -> None:
        object.__setattr__(self, "clock", Clock.parse(self.clock, "clock"))
        if self.late_updates < 1 or self.refine_steps < 0:
            raise ValueError(
                f"late updates must be >= 1 and refine steps >= 0, got {self.late_updates} and {self.refine_steps}"
            )


@dataclass(kw_only=True)
class Plan:
    path: np.ndarray | None  # (K, D), or None on failure
    time_denoise_s: float = 0.0
    time_stitch_s: float = 0.0
    time_total_s: float = 0.0
    failure: str | None = None
    stitching: StitchResult | None = None

    @classmethod
    def stitched(cls, result: StitchResult, denoise_s: float, stitch_s: float, total_s: float) -> Plan:
        """A stitching planner's plan: the final path (smoothed when smoothing found one), or None and the
        failure."""
        return cls(
            path=result.final if result.success else None,
            time_denoise_s=denoise_s,
            time_stitch_s=stitch_s,
            time_total_s=total_s,
            failure=result.failure,
            stitching=result,
        )


@dataclass(frozen=True)
class Planner:
    """A named planner. Subclasses implement :meth:`run`."""

    name: str
    description: str

    @property
    def space(self) -> Space | None:
        """The space of the model the planner samples from, or None if it uses none."""
        return None

    def run(self, context: Context, options: Options) -> Plan:
        raise NotImplementedError
