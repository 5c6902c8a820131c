"""Denoising speed of the diffusion planners: the time to stream all T + 1 steps.

    python benchmarks/bench_sampler.py [--runs 3] [--heldout 6] [--mbm 8] [--planners gpd,gpd-7g,pd,waypoint]
                                  [--reference 4] [--device cpu] [--threads 1] [--timing-steps T]
                                  [--late-updates L] [--refine-steps R]

Problems: the first ``--heldout`` of each held-out family (scenes/heldout) and the first
``--mbm`` of each MotionBenchMaker set (../shared/benchmarks, when present). For each
planner and ``--runs`` seeds per problem: median and p90 of the denoising time (what
``Plan.time_denoise_s`` measures), then the per-step breakdown, each timed in place:

- UNet: the denoiser's forward passes;
- costs: the guide costs, collision flags and gradients (``guide_costs_and_gradient``:
  the compiled kernel on the CPU); an unguided planner computes none unless a sink reads them;
- rest: all else (the DDPM update, noise, normalisation, records).

Then the eager reference (``guide_costs_and_collisions`` + autograd) replayed on the
recorded steps of one seed of the first ``--reference`` problems, per step, and its
ratio to the kernel replayed on the same steps. ``--threads`` (default 1) sets torch's threads and the
kernel's (``cost_kernel.set_threads``). ``--clock cpu`` times in this process's CPU seconds, which other
processes on a loaded machine do not inflate (with one thread; with more it counts every thread's).

``--timing-steps T`` times each planner with a cosine schedule of T steps instead of its model's (EDMP and
MPD denoise waypoints in T = 256 steps): the shipped networks were trained with T = 64, so beyond that they
are called at timesteps they never saw and the samples mean nothing. Only the time is measured, which a
network trained with T steps of the same architecture would take too.

``--late-updates`` and ``--refine-steps`` are the sampler's levers, with the planners' defaults; their
extra guidance steps count in the denoising time, not in the steps that the per-step figures divide by.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import torch

import gpd_viz.diffusion.sampler as sampler
from gpd_viz.clock import Clock
from gpd_viz.costs import PRESETS, guide_costs_and_collisions, guide_costs_and_gradient
from gpd_viz.diffusion.schedule import cosine_schedule
from gpd_viz.importers import load_problems
from gpd_viz.kernel import guide as cost_kernel
from gpd_viz.planners import (
    PLANNERS,
    SAMPLER_FLAGS,
    Context,
    Options,
    ProblemError,
    add_sampler_arguments,
    diffusion_steps,
    load_model,
)

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT.parent / "shared" / "benchmarks" / "motionbenchmaker"

HELDOUT = ("cubby", "dresser", "merged_cubby", "tabletop")
MBM = ("bookshelf_small_panda", "box_panda", "table_pick_panda")
CLOCK = Clock.WALL  # --clock


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


class Stopwatch:
    """Sums the time between begin() and end() calls."""

    def __init__(self, device: str):
        self.total, self.device, self._start = 0.0, device, 0.0

    def begin(self, *_) -> None:
        sync(self.device)
        self._start = CLOCK.now()

    def end(self, *_) -> None:
        sync(self.device)
        self.total += CLOCK.now() - self._start


def timed_costs(watch: Stopwatch):
    """``guide_costs_and_gradient`` that adds its time to ``watch``: the sampler's costs, timed in place."""

    def costs(*args, **kwargs):
        watch.begin()
        try:
            return guide_costs_and_gradient(*args, **kwargs)
        finally:
            watch.end()

    return costs


def replay(context: Context, name: str, steps: list, device: str, reference: bool) -> float:
    """Seconds for the costs, flags and gradients of recorded steps, by the kernel or the eager reference."""
    guides, space = PRESETS[PLANNERS[name].preset], PLANNERS[name].space
    sync(device)
    start = CLOCK.now()
    for step in steps:
        with_grad = PLANNERS[name].guidance and step.t > 0
        if not reference:
            guide_costs_and_gradient(context.spheres, guides, sampler.decode(step.x, space), with_grad)
            continue
        x = step.x.clone().requires_grad_(with_grad)
        with torch.set_grad_enabled(with_grad):
            terms, _ = guide_costs_and_collisions(context.spheres, guides, sampler.decode(x, space))
            if with_grad:
                torch.autograd.grad(terms["total"].sum(), x)
    sync(device)
    return CLOCK.now() - start


def patch_schedules(steps: int, device: str) -> None:
    """Every model loaded from here on samples with a cosine schedule of ``steps`` steps (timing only)."""
    import dataclasses

    import gpd_viz.planners.diffusion as diffusion

    load = diffusion.load_model

    def with_schedule(space, options):
        return dataclasses.replace(load(space, options), schedule=cosine_schedule(steps, device=device))

    diffusion.load_model = with_schedule


def p90(values: list[float]) -> float:
    return statistics.quantiles(values, n=10)[-1] if len(values) > 1 else values[0]


def problems(heldout: int, mbm: int) -> list:
    found = [p for name in HELDOUT for p in load_problems(ROOT / "scenes" / "heldout" / name)[:heldout]]
    if mbm and BENCHMARKS.exists():
        found += [p for name in MBM for p in load_problems(BENCHMARKS / name)[:mbm]]
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3, help="seeds per problem")
    parser.add_argument("--heldout", type=int, default=6, help="problems per held-out family")
    parser.add_argument("--mbm", type=int, default=8, help="problems per MotionBenchMaker set")
    parser.add_argument("--planners", default="gpd,gpd-7g,pd,waypoint")
    parser.add_argument("--reference", type=int, default=4, help="problems replayed with the eager reference")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--timing-steps", type=int, default=None, help="time T-step sampling (samples meaningless)")
    parser.add_argument("--clock", choices=("wall", "cpu"), default="wall", help="cpu: this process's CPU seconds")
    add_sampler_arguments(parser)
    args = parser.parse_args()
    levers = {name: getattr(args, name) for _, name, _, _ in SAMPLER_FLAGS}
    global CLOCK
    CLOCK = Clock(args.clock)
    if args.timing_steps is not None:
        patch_schedules(args.timing_steps, args.device)
    torch.set_num_threads(args.threads)
    cost_kernel.set_threads(args.threads)

    contexts = []
    for problem in problems(args.heldout, args.mbm):
        try:
            contexts.append(Context.build(problem.scene, device=args.device))
        except ProblemError:
            continue
    print(
        f"{len(contexts)} valid problems, {args.runs} seeds each, {args.device}, {torch.get_num_threads()} thread(s), "
        + ", ".join(f"{name} {value}" for name, value in levers.items())
    )
    for name in args.planners.split(","):
        planner = PLANNERS[name]
        net = load_model(planner.space, Options(device=args.device)).net
        list(diffusion_steps(planner, contexts[0], Options(samples=4, device=args.device)))  # warm-up
        unet, costs = Stopwatch(args.device), Stopwatch(args.device)
        hooks = [net.register_forward_pre_hook(unet.begin), net.register_forward_hook(unet.end)]
        sampler.guide_costs_and_gradient = timed_costs(costs)
        totals, step_count, kernel_s, reference_s, replayed_steps = [], 0, 0.0, 0.0, 0
        try:
            for k, context in enumerate(contexts):
                for seed in range(args.runs):
                    sync(args.device)
                    start = CLOCK.now()
                    steps = list(diffusion_steps(planner, context, Options(seed=seed, device=args.device, **levers)))
                    sync(args.device)
                    totals.append(CLOCK.now() - start)
                    step_count += len(steps)
                if k < args.reference:
                    kernel_s += replay(context, name, steps, args.device, reference=False)
                    reference_s += replay(context, name, steps, args.device, reference=True)
                    replayed_steps += len(steps)
        finally:
            sampler.guide_costs_and_gradient = guide_costs_and_gradient
            for hook in hooks:
                hook.remove()
        per = 1e3 / step_count
        rest = sum(totals) - unet.total - costs.total
        replayed = 1e3 / max(replayed_steps, 1)  # per replayed step
        batch = len(PRESETS[planner.preset]) * Options().samples
        line = (
            f"{name:8s} ({batch} samples): median {statistics.median(totals):.3f} s, p90 {p90(totals):.3f} s "
            f"over {len(totals)} runs | per step {sum(totals) * per:.2f} ms = UNet {unet.total * per:.2f} "
            f"+ costs {costs.total * per:.2f} + rest {rest * per:.2f}"
        )
        if replayed_steps:
            line += (
                f" | replayed per step: kernel {kernel_s * replayed:.2f} ms, eager reference "
                f"{reference_s * replayed:.2f} ms ({reference_s / kernel_s:.1f}x)"
            )
        print(line)
    for context in contexts:
        context.close()


if __name__ == "__main__":
    main()
