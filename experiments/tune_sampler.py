"""The sampler's own levers on the validation problems: more guidance steps late in the schedule, and
noise-free guidance steps on the final samples.

    python experiments/tune_sampler.py [--per-family 10] [--planner gpd] [--variants 1/0,3/0,1/4,3/4]

A variant ``L/R`` plans with ``Options(late_updates=L, refine_steps=R)``: L guidance steps per denoising
step in the schedule's last quarter (MPD takes several there), R guidance steps after the last one. Every
variant plans the same problems with the same seeds (problem k of the list with seed k) and pybullet
judges each path, as bench does. Prints per variant the problems solved, the median denoising time, the
median jerk of its solutions, the problems that it solves and the first variant does not, and the
reverse, and the problems solved per family.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
from pathlib import Path

import torch
from tqdm import tqdm

from gpd_viz.bench import run_problem
from gpd_viz.importers import first_of_each_set, load_problems
from gpd_viz.planners import Options, get_planner

VALIDATION = Path(__file__).resolve().parents[1] / "scenes" / "validation"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--per-family", type=int, default=10)
    parser.add_argument("--planner", default="gpd")
    parser.add_argument("--variants", default="1/0,3/0,1/4,3/4")
    args = parser.parse_args()
    torch.set_num_threads(1)
    problems = first_of_each_set(load_problems(VALIDATION), args.per_family)
    planner = get_planner(args.planner)
    families = list(dict.fromkeys(p.set for p in problems))
    results = {}
    for variant in args.variants.split(","):
        late, refine = (int(v) for v in variant.split("/"))
        options = Options(late_updates=late, refine_steps=refine, clock="cpu")
        solved, times, jerks = set(), [], []
        for k, p in enumerate(tqdm(problems, desc=f"{args.planner} {variant}", unit="problem")):
            (record,) = run_problem(p, [planner], dataclasses.replace(options, seed=k))
            if record.success:
                solved.add(k)
                jerks.append(record.jerk)
            times.append(record.time_denoise_s)
        results[variant] = solved
        by_family = {f: sum(k in solved for k, p in enumerate(problems) if p.set == f) for f in families}
        first = results[next(iter(results))]
        print(
            f"{args.planner} late {late} refine {refine}: {len(solved)}/{len(problems)} solved, median denoising "
            f"{statistics.median(times):.3f} s, median jerk {statistics.median(jerks or [0]):.0f}; "
            f"against the first: +{len(solved - first)} -{len(first - solved)}",
            flush=True,
        )
        print("    " + ", ".join(f"{f} {n}" for f, n in by_family.items()), flush=True)


if __name__ == "__main__":
    main()
