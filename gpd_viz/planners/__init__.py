"""One interface for every planner: the GPD variants, their baselines and RRT-Connect.

A :class:`Context` holds what all planners of one problem share (robot, exact and
sphere checkers, start and resolved goal). ``PLANNERS[name].run(context, options)``
returns a :class:`Plan`: a path (K, 7) or a failure, with the time split into
denoising and stitching. Success is judged elsewhere (:mod:`gpd_viz.evaluation`),
the same way for every planner.

| name          | what                                                                |
|---------------|---------------------------------------------------------------------|
| `pd`          | unguided polynomial prior, lowest-cost sample                       |
| `gpd`         | polynomial diffusion with one guide (1G)                            |
| `gpd-7g`      | polynomial diffusion with the 7-guide ensemble                      |
| `gpds`        | `gpd` + stitching of the last 5 steps' samples                      |
| `pds`         | `pd` + stitching                                                    |
| `gs`          | stitching over 1000 Gaussian-sampled polynomials (no diffusion)     |
| `waypoint`    | guided diffusion in waypoint space (7 x 50; MPD / EDMP-1G style)    |
| `rrt-connect` | OMPL RRT-Connect + simplification                                   |

One module per family (:mod:`.diffusion`, :mod:`.gaussian`, :mod:`.rrt`), each listing its
planners in ``PLANNERS``; a new family is one more module and one more entry in
:data:`.catalog.FAMILIES`.

The app runs the diffusion planners, whose steps it shows (:data:`APP_PLANNERS`), and stitches after
every run, so a stitching planner's run in the app is its diffusion planner's run (:data:`APP_PLANNER_OF`).
Those two, and the sampler's command-line flags, are defined here; every other name is imported
on first use, because the planners import torch and a command line lists the app's planners before it
needs them.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ..lazy import lazy_names

APP_PLANNERS = ("gpd", "gpd-7g", "pd", "waypoint")
APP_PLANNER_OF = {"gpds": "gpd", "pds": "pd"}
# The sampler's levers as flags of every command that plans: (flag, Options field, default, help).
SAMPLER_FLAGS = (
    ("--late-updates", "late_updates", 1, "guidance steps per denoising step in the schedule's last quarter"),
    ("--refine-steps", "refine_steps", 32, "noise-free guidance steps on the final samples"),
)
# The levers' values in records and replay commands that name none: those written before the levers.
LEVERS_UNNAMED = {"late_updates": 1, "refine_steps": 0}


def add_sampler_arguments(parser) -> None:
    """The :data:`SAMPLER_FLAGS` on an ``argparse`` parser."""
    for flag, name, default, text in SAMPLER_FLAGS:
        parser.add_argument(flag, dest=name, type=int, default=default, help=f"{text} (default: {default})")


_HOMES = {
    "Options": "base",
    "Plan": "base",
    "Planner": "base",
    "FAMILIES": "catalog",
    "PLANNERS": "catalog",
    "get_planner": "catalog",
    "Context": "context",
    "ProblemError": "context",
    "DiffusionPlanner": "diffusion",
    "best_final_sample": "diffusion",
    "diffusion_steps": "diffusion",
    "gaussian_polynomials": "gaussian",
    "CHECKPOINTS": "models",
    "DEFAULT_CHECKPOINTS": "models",
    "Model": "models",
    "checkpoint_paths": "models",
    "load_model": "models",
    "SELECTION_GUIDE": "stitch",
    "STITCH_LAST_STEPS": "stitch",
    "selection_cost": "stitch",
    "stitch_candidates": "stitch",
    "stitch_stream": "stitch",
}

__all__, __getattr__, __dir__ = lazy_names(
    __name__, _HOMES, ("APP_PLANNERS", "APP_PLANNER_OF", "SAMPLER_FLAGS", "LEVERS_UNNAMED", "add_sampler_arguments")
)


if TYPE_CHECKING:  # for type checkers and editors; at run time __getattr__ imports on first use
    from .base import Options, Plan, Planner
    from .catalog import FAMILIES, PLANNERS, get_planner
    from .context import Context, ProblemError
    from .diffusion import DiffusionPlanner, best_final_sample, diffusion_steps
    from .gaussian import gaussian_polynomials
    from .models import CHECKPOINTS, DEFAULT_CHECKPOINTS, Model, checkpoint_paths, load_model
    from .stitch import SELECTION_GUIDE, STITCH_LAST_STEPS, selection_cost, stitch_candidates, stitch_stream
