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
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import torch

from . import bernstein
from .collision import ExactChecker, SphereChecker
from .costs import PRESETS, Guide, guide_costs_and_gradient
from .diffusion.checkpoint import load_checkpoint
from .diffusion.sampler import Step, guided_steps
from .diffusion.schedule import cosine_schedule, respaced
from .ompl_planner import plan as ompl_plan
from .robot import Robot
from .scene import Scene
from .stitching import StitchResult, run_to_end, stitch_steps
from .validity import check_problem

CHECKPOINTS = Path(__file__).resolve().parents[1] / "checkpoints"
DEFAULT_CHECKPOINTS = {"polynomial": CHECKPOINTS / "gpd_panda.pt", "waypoint": CHECKPOINTS / "waypoint_panda.pt"}
STITCH_LAST_STEPS = 5  # candidates for stitching: the samples of the last 5 diffusion steps
# Ranks candidates for every planner alike: sphere penetration with no clearance, limits, self-collision.
SELECTION_GUIDE = Guide("selection", "intersection", 0.0)


class ProblemError(ValueError):
    """The problem itself is invalid (start or goal), so no planner can solve it."""


@dataclass
class Context:
    """Everything the planners of one problem share. Close it (or use ``with``) to free pybullet."""

    scene: Scene
    robot: Robot
    exact: ExactChecker
    spheres: SphereChecker
    start: np.ndarray  # (7,)
    goal: np.ndarray  # (7,): the joint goal, or the IK solution of a pose goal

    @classmethod
    def build(cls, scene: Scene, device: torch.device | str = "cpu", seed: int = 0) -> Context:
        """Checkers for ``scene`` and its resolved goal; :class:`ProblemError` if start or goal is invalid."""
        robot = _robot(scene.robot.urdf, scene.robot.finger_opening, str(device), scene.robot.attached)
        exact = ExactChecker(scene, robot)
        report = check_problem(scene, exact, seed)
        if not report.valid:
            exact.close()
            raise ProblemError("; ".join(report.messages()))
        return cls(scene, robot, exact, SphereChecker(scene, robot), np.asarray(scene.start, dtype=np.float64),
                   np.asarray(report.goal, dtype=np.float64))

    def close(self) -> None:
        self.exact.close()

    def __enter__(self) -> Context:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@lru_cache(maxsize=4)
def _robot(urdf: str | None, finger_opening: float, device: str, attached: tuple) -> Robot:
    return Robot(urdf, finger_opening, device, attached=attached)


@dataclass(frozen=True)
class Options:
    samples: int = 32  # per guide
    seed: int = 0
    scale: float = 1.0  # multiplies every guide's scale
    steps: int | None = None  # diffusion steps; fewer than the model's T respace its schedule
    rrt_time: float = 2.0  # s, for rrt-connect
    stitch_time: float = 5.0  # s, bound on the whole stitching
    smooth: bool = True  # replace a stitched path by the lowest-degree free polynomial near it
    gaussian_samples: int = 1000  # for gs
    gaussian_std: float = 0.3  # rad, noise on gs's interior control points
    checkpoints: dict[str, Path] | None = None  # space -> checkpoint; defaults to DEFAULT_CHECKPOINTS
    device: str = "cpu"


@dataclass
class Plan:
    path: np.ndarray | None  # (K, 7), or None on failure
    time_denoise_s: float = 0.0
    time_stitch_s: float = 0.0
    time_total_s: float = 0.0
    failure: str | None = None
    stitching: StitchResult | None = None


@dataclass(frozen=True)
class Model:
    net: torch.nn.Module
    schedule: object
    normalisation: object
    card: dict
    path: Path


@lru_cache(maxsize=8)
def _load_model(path: str, device: str) -> Model:
    net, config, norm, card = load_checkpoint(path, device)
    return Model(net, cosine_schedule(config.T, device=device), norm, card, Path(path))


def load_model(space: str, options: Options = Options()) -> Model:
    """The checkpoint for ``space`` ("polynomial" or "waypoint"), loaded once per path and device."""
    path = Path((options.checkpoints or {}).get(space, DEFAULT_CHECKPOINTS[space]))
    if not path.exists():
        command = f"python -m gpd_viz train data/train --out {path}" + (" --space waypoint" if space == "waypoint" else "")
        raise FileNotFoundError(f"{path}: no {space} checkpoint; train one with `{command}`")
    model = _load_model(str(path), options.device)
    if model.net.config.space != space:
        raise ValueError(f"{path}: the model is for the {model.net.config.space!r} space, expected {space!r}")
    return model


@dataclass(frozen=True)
class Planner:
    name: str
    description: str
    run: Callable[[Context, Options], Plan]
    space: str | None = None  # diffusion planners: the model's space
    preset: str | None = None  # diffusion planners: the guide preset
    guidance: bool = True


def diffusion_steps(planner: Planner, context: Context, options: Options = Options(),
                    guides: tuple[Guide, ...] | None = None) -> Iterator[Step]:
    """The step stream of a diffusion planner (T + 1 :class:`Step` records); the app and recorder consume it."""
    if planner.space is None:
        raise ValueError(f"planner {planner.name!r} is not a diffusion planner")
    model = load_model(planner.space, options)
    guides = guides if guides is not None else PRESETS[planner.preset]
    guides = tuple(dataclasses.replace(g, scale=g.scale * options.scale) for g in guides)
    generator = torch.Generator(device=options.device).manual_seed(options.seed)
    schedule = model.schedule if options.steps is None else respaced(model.schedule, options.steps)
    return guided_steps(model.net, schedule, model.normalisation, context.spheres, guides, options.samples,
                        context.start, context.goal, generator, guidance=planner.guidance)


def selection_cost(context: Context, q: torch.Tensor) -> torch.Tensor:
    """(M, H, 7) -> (M,) the common ranking cost of candidate trajectories."""
    terms, _, _ = guide_costs_and_gradient(context.spheres, (SELECTION_GUIDE,), q[None].float(), with_grad=False)
    return terms["total"][0]


def _best(context: Context, q: torch.Tensor) -> np.ndarray:
    return q[int(selection_cost(context, q).argmin())].double().cpu().numpy()


def stitch_candidates(steps: list[Step]) -> tuple[torch.Tensor, torch.Tensor]:
    """The samples of the last :data:`STITCH_LAST_STEPS` records of a step stream, all guides: (M, H, 7),
    and (M,) True for those of the final step."""
    kept = [s for s in steps if s.t < STITCH_LAST_STEPS]
    final = torch.cat([torch.full((s.q.shape[0] * s.q.shape[1],), s is kept[-1]) for s in kept])
    return torch.cat([s.q.flatten(0, 1) for s in kept]), final


def stitch_stream(context: Context, candidates: torch.Tensor, options: Options = Options(),
                  final: torch.Tensor | None = None):
    """The stitching records (window checks, attempts, segments) over candidates (M, H, 7), ranked by
    :func:`selection_cost`; the generator returns the :class:`StitchResult`.

    With ``final`` (M,) bool, the roll-out starts from the best final sample: the earlier steps' samples
    still carry noise (jerk), so they serve as stitch targets, and a free final sample is kept as it is.
    """
    costs = selection_cost(context, candidates)
    if final is not None:
        costs = torch.where(final.to(costs.device), costs, costs.max() + 1 + costs)
    costs = costs.cpu().numpy()
    return stitch_steps(context.exact, candidates.double().cpu().numpy(), costs, seed=options.seed,
                        time_limit=options.stitch_time, spheres=context.spheres if options.smooth else None)


def _stitch(context: Context, candidates: torch.Tensor, options: Options,
            final: torch.Tensor | None = None) -> tuple[StitchResult, float]:
    t0 = time.perf_counter()
    result = run_to_end(stitch_stream(context, candidates, options, final))
    return result, time.perf_counter() - t0


def _run_diffusion(planner: Planner, with_stitching: bool) -> Callable[[Context, Options], Plan]:
    def run(context: Context, options: Options) -> Plan:
        t0 = time.perf_counter()
        kept = [s for s in diffusion_steps(planner, context, options) if s.t < STITCH_LAST_STEPS]
        denoise = time.perf_counter() - t0
        if not with_stitching:
            path = _best(context, kept[-1].q.flatten(0, 1))
            return Plan(path, denoise, 0.0, time.perf_counter() - t0)
        candidates, final = stitch_candidates(kept)
        result, stitch_s = _stitch(context, candidates, options, final)
        return Plan(result.final if result.success else None, denoise, stitch_s, time.perf_counter() - t0,
                    result.failure, result)
    return run


def gaussian_polynomials(start: torch.Tensor, goal: torch.Tensor, n: int, std: float, lower: torch.Tensor,
                         upper: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
    """n polynomials (n, 7, L): the straight line start -> goal plus N(0, std^2) on the interior points, in limits."""
    s = torch.linspace(0, 1, bernstein.DEGREE + 1, dtype=start.dtype, device=start.device)
    line = start[:, None] + (goal - start)[:, None] * s  # (7, L)
    noise = torch.randn((n, *line.shape), generator=generator, dtype=start.dtype, device=start.device) * std
    noise[..., 0] = noise[..., -1] = 0
    return torch.minimum(torch.maximum(line + noise, lower[:, None]), upper[:, None])


def _run_gaussian(context: Context, options: Options) -> Plan:
    t0 = time.perf_counter()
    robot = context.robot
    start = torch.as_tensor(context.start, dtype=robot.dtype, device=robot.device)
    goal = torch.as_tensor(context.goal, dtype=robot.dtype, device=robot.device)
    generator = torch.Generator(device=robot.device).manual_seed(options.seed)
    alpha = gaussian_polynomials(start, goal, options.gaussian_samples, options.gaussian_std, robot.lower,
                                 robot.upper, generator)
    q = bernstein.decode(alpha).transpose(-1, -2)
    sample_s = time.perf_counter() - t0
    result, stitch_s = _stitch(context, q, options)
    return Plan(result.final if result.success else None, sample_s, stitch_s, time.perf_counter() - t0,
                result.failure, result)


def _run_rrt(context: Context, options: Options) -> Plan:
    result = ompl_plan(context.exact, context.start, context.goal, time_limit=options.rrt_time, seed=options.seed)
    return Plan(result.path if result.solved else None, 0.0, 0.0, result.time_s, result.failure)


def _registry() -> dict[str, Planner]:
    specs = [  # name, description, space, preset, guidance, stitching
        ("pd", "unguided polynomial prior", "polynomial", "1g", False, False),
        ("gpd", "guided polynomial diffusion, 1 guide", "polynomial", "1g", True, False),
        ("gpd-7g", "guided polynomial diffusion, 7 guides", "polynomial", "7g", True, False),
        ("gpds", "gpd + stitching", "polynomial", "1g", True, True),
        ("pds", "unguided prior + stitching", "polynomial", "1g", False, True),
        ("waypoint", "guided waypoint diffusion (MPD / EDMP-1G style)", "waypoint", "1g", True, False),
    ]
    planners = {}
    for name, description, space, preset, guidance, stitching in specs:
        spec = Planner(name, description, lambda c, o: None, space, preset, guidance)
        planners[name] = dataclasses.replace(spec, run=_run_diffusion(spec, stitching))
    planners["gs"] = Planner("gs", "stitching over 1000 Gaussian-sampled polynomials", _run_gaussian)
    planners["rrt-connect"] = Planner("rrt-connect", "OMPL RRT-Connect + simplification", _run_rrt)
    return planners


PLANNERS: dict[str, Planner] = _registry()


def get_planner(name: str) -> Planner:
    if name not in PLANNERS:
        raise ValueError(f"unknown planner {name!r}; choose from {', '.join(PLANNERS)}")
    return PLANNERS[name]
