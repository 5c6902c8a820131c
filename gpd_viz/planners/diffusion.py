"""The diffusion planners: sample a prior (polynomial or waypoint space) under guidance, keep the best
final sample or stitch the samples of the last steps."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import torch

from ..costs import PRESETS, Guide, Preset
from ..diffusion.denoiser import Space
from ..diffusion.sampler import Step, guided_steps
from ..diffusion.schedule import respaced
from .base import Options, Plan, Planner
from .context import Context
from .models import DEFAULT_CHECKPOINTS, Model, checkpoint_for, load_model
from .stitch import STITCH_LAST_STEPS, selection_cost, stitch, stitch_candidates


@dataclass(frozen=True)
class DiffusionPlanner(Planner):
    """Guided (or, without ``guidance``, unguided) diffusion in ``space`` with the guides of ``preset``."""

    space: Space = Space.POLYNOMIAL  # overrides Planner.space
    preset: Preset = Preset.ONE_GUIDE
    guidance: bool = True
    stitching: bool = False  # stitch the samples of the last steps instead of keeping the best final one

    def __post_init__(self) -> None:
        object.__setattr__(self, "space", Space.parse(self.space, f"planner {self.name!r}: space"))
        object.__setattr__(self, "preset", Preset.parse(self.preset, f"planner {self.name!r}: preset"))

    def run(self, context: Context, options: Options) -> Plan:
        t0 = options.clock.now()
        kept = [s for s in diffusion_steps(self, context, options) if s.t < STITCH_LAST_STEPS]
        denoise = options.clock.now() - t0
        if not self.stitching:
            path = best_final_sample(context, kept[-1])
            return Plan(path=path, time_denoise_s=denoise, time_total_s=options.clock.now() - t0)
        candidates, final = stitch_candidates(kept)
        result, stitch_s = stitch(context, candidates, options, final)
        return Plan.stitched(result, denoise, stitch_s, options.clock.now() - t0)


def best_final_sample(context: Context, final: Step) -> np.ndarray:
    """(H, 7): the answer of a planner without stitching, the final step's sample of lowest
    :func:`selection_cost` over all guides."""
    q = final.q.flatten(0, 1)
    return q[int(selection_cost(context, q).argmin())].double().cpu().numpy()


def _check_robot(model: Model, context: Context) -> None:
    """ValueError if ``model`` is a prior for other joints than the scene's robot, saying which prior to give."""
    joints = tuple(model.card["robot"]["joints"])
    if joints == context.robot.joint_names:
        return
    shipped = checkpoint_for(model.net.config.space, robot=context.scene.robot)
    if shipped != DEFAULT_CHECKPOINTS[model.net.config.space]:
        fix = f"leave out --checkpoint for its shipped prior, {shipped}"
    else:
        fix = "train one on this robot's data (python -m gpd_viz train DATA --out FILE) and give it with --checkpoint"
    raise ValueError(
        f"{model.path}: a prior for {model.card['robot']['urdf']} (joints {', '.join(joints)}), but the scene's "
        f"robot {context.robot.urdf.name} has joints {', '.join(context.robot.joint_names)}; {fix}"
    )


def diffusion_steps(
    planner: Planner, context: Context, options: Options = Options(), guides: tuple[Guide, ...] | None = None
) -> Iterator[Step]:
    """The step stream of a diffusion planner (T + 1 :class:`Step` records); the app and recorder consume it."""
    if not isinstance(planner, DiffusionPlanner):
        raise ValueError(f"planner {planner.name!r} is not a diffusion planner")
    model = load_model(planner.space, options, context.scene.robot)
    _check_robot(model, context)
    guides = guides if guides is not None else PRESETS[planner.preset]
    guides = tuple(dataclasses.replace(g, scale=g.scale * options.scale) for g in guides)
    generator = torch.Generator(device=options.device).manual_seed(options.seed)
    schedule = model.schedule if options.steps is None else respaced(model.schedule, options.steps)
    return guided_steps(
        model.net,
        schedule,
        model.normalisation,
        context.spheres,
        guides,
        options.samples,
        context.start,
        context.goal,
        generator,
        guidance=planner.guidance,
        late_updates=options.late_updates,
        refine_steps=options.refine_steps,
    )


PLANNERS = (
    DiffusionPlanner("pd", "unguided polynomial prior", guidance=False),
    DiffusionPlanner("gpd", "guided polynomial diffusion, 1 guide"),
    DiffusionPlanner("gpd-7g", "guided polynomial diffusion, 7 guides", preset=Preset.SEVEN_GUIDES),
    DiffusionPlanner("gpds", "gpd + stitching", stitching=True),
    DiffusionPlanner("pds", "unguided prior + stitching", guidance=False, stitching=True),
    DiffusionPlanner("waypoint", "guided waypoint diffusion (MPD / EDMP-1G style)", Space.WAYPOINT),
)
