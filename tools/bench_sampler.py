"""Denoising speed of the diffusion planners: the time to stream all T + 1 steps.

    python tools/bench_sampler.py [--runs 5] [--problems 2] [--planners gpd,gpd-7g,pd] [--device cpu]

For each planner, over the first ``--problems`` held-out problems of each set and
``--runs`` seeds: median and p90 of the denoising time (what ``Plan.time_denoise_s``
measures), then the per-step breakdown:

- UNet: the denoiser's forward passes, timed in place by module hooks;
- FK + cost + backward: the guide costs (and the collision flags) of every recorded
  step of one seed per problem, replayed with their gradient as the sampler computes them;
- rest: all else (the DDPM update, noise, normalisation, records).

Set ``OMP_NUM_THREADS`` (default here: 1 thread) to compare like with like.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from gpd_viz.costs import PRESETS, guide_costs_and_collisions  # noqa: E402
from gpd_viz.diffusion.sampler import decode  # noqa: E402
from gpd_viz.importers import load_problems  # noqa: E402
from gpd_viz.planners import PLANNERS, Context, Options, ProblemError, diffusion_steps, load_model  # noqa: E402

SETS = ("dresser", "cubby", "tabletop")


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


class UNetTimer:
    """Sums the wall time of a module's forward passes."""

    def __init__(self, net: torch.nn.Module, device: str):
        self.total, self.calls, self._start, self.device = 0.0, 0, 0.0, device
        self._hooks = [net.register_forward_pre_hook(self._begin), net.register_forward_hook(self._end)]

    def _begin(self, *_) -> None:
        sync(self.device)
        self._start = time.perf_counter()

    def _end(self, *_) -> None:
        sync(self.device)
        self.total += time.perf_counter() - self._start
        self.calls += 1

    def close(self) -> None:
        for hook in self._hooks:
            hook.remove()


def cost_time(context: Context, name: str, steps: list, device: str) -> float:
    """Seconds for the guide costs, collision flags and gradients of every recorded step, as in the sampler."""
    guides = PRESETS[PLANNERS[name].preset]
    space = PLANNERS[name].space
    sync(device)
    start = time.perf_counter()
    for step in steps:
        with_grad = PLANNERS[name].guidance and step.t > 0
        x = step.x.clone().requires_grad_(with_grad)
        with torch.set_grad_enabled(with_grad):
            terms, _ = guide_costs_and_collisions(context.spheres, guides, decode(x, space))
            if with_grad:
                torch.autograd.grad(terms["total"].sum(), x)
    sync(device)
    return time.perf_counter() - start


def p90(values: list[float]) -> float:
    return statistics.quantiles(values, n=10)[-1] if len(values) > 1 else values[0]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5, help="seeds per problem")
    parser.add_argument("--problems", type=int, default=2, help="problems per held-out set")
    parser.add_argument("--planners", default="gpd,gpd-7g,pd")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    contexts = []
    for name in SETS:
        for problem in load_problems(ROOT / "scenes" / "heldout" / name)[:args.problems]:
            try:
                contexts.append((problem, Context.build(problem.scene, device=args.device)))
            except ProblemError:
                continue
    print(f"{len(contexts)} problems ({', '.join(SETS)}), {args.runs} seeds each, {args.device}, "
          f"{torch.get_num_threads()} thread(s)")
    for name in args.planners.split(","):
        planner = PLANNERS[name]
        net = load_model(planner.space, Options(device=args.device)).net
        list(diffusion_steps(planner, contexts[0][1], Options(samples=4, device=args.device)))  # warm-up
        totals, unet, costs, step_count = [], 0.0, 0.0, 0
        timer = UNetTimer(net, args.device)
        for _, context in contexts:
            for seed in range(args.runs):
                options = Options(seed=seed, device=args.device)
                sync(args.device)
                start = time.perf_counter()
                steps = list(diffusion_steps(planner, context, options))
                sync(args.device)
                totals.append(time.perf_counter() - start)
                step_count += len(steps)
            costs += cost_time(context, name, steps, args.device) * args.runs  # one seed replayed per problem
        timer.close()
        unet = timer.total
        per = 1e3 / step_count
        rest = sum(totals) - unet - costs
        batch = len(PRESETS[planner.preset]) * Options().samples
        print(f"{name:7s} ({batch} samples): median {statistics.median(totals):.3f} s, p90 {p90(totals):.3f} s "
              f"over {len(totals)} runs | per step {sum(totals) * per:.2f} ms = UNet {unet * per:.2f} "
              f"+ FK/cost/backward {costs * per:.2f} + rest {rest * per:.2f}")
    for _, context in contexts:
        context.close()


if __name__ == "__main__":
    main()
