"""The prior's scaling curve: per trained prior, its unguided collision-free sample rate and gpd's success on
the validation problems, and its UNet's time per step; then the plot docs/prior_scaling.png.

    python experiments/prior_scaling.py evaluate CHECKPOINT [CHECKPOINT ...] [--per-family 10] [--samples 32]
    python experiments/prior_scaling.py plot [--per-family 10]

``evaluate`` adds one entry per checkpoint to docs/prior_scaling.json (a checkpoint already there, by
name and content, on the same problems, is skipped), on the first ``--per-family`` problems of each family
of scenes/validation:

- **unguided**: the share of the prior's own samples (no guidance, seed k on problem k) that pybullet passes
  along the whole densified path;
- **gpd**: gpd's success with this prior (bench's verdict; problem k of the list planned with seed k);
- **UNet ms per step** at 32 and 224 samples on the fast inference path, one thread, CPU clock, the median
  of 50 calls.

``plot`` draws both rates against the number of training trajectories, one line per model size and data
set, with 95 % Wilson intervals. Nothing here reads a benchmark set: the validation problems exist for choosing models.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import statistics
import time
from pathlib import Path

import torch
from tqdm import tqdm

from gpd_viz.bench import checkpoint_id, run_problem, wilson
from gpd_viz.collision import ExactChecker
from gpd_viz.diffusion.checkpoint import load_checkpoint
from gpd_viz.diffusion.denoiser import Space, parameter_count
from gpd_viz.diffusion.prior import sample_prior
from gpd_viz.diffusion.sampler import decode
from gpd_viz.diffusion.schedule import cosine_schedule
from gpd_viz.importers import first_of_each_set, load_problems
from gpd_viz.planners import Options, get_planner

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "docs" / "prior_scaling.json"
PICTURE = ROOT / "docs" / "prior_scaling.png"
VALIDATION = ROOT / "scenes" / "validation"


def validation_problems(per_family: int) -> list:
    """The first ``per_family`` problems of each validation family: those of ``bench scenes/validation --limit``."""
    return first_of_each_set(load_problems(VALIDATION), per_family)


@torch.no_grad()
def unet_milliseconds(model, batch: int, calls: int = 50) -> float:
    """Median CPU ms of one fast-path UNet call on ``batch`` samples."""
    fast = model.inference()
    x = torch.randn(batch, model.config.channels, model.config.length)
    fast(x, 17)
    times = []
    for _ in range(calls):
        start = time.process_time()
        fast(x, 17)
        times.append((time.process_time() - start) * 1e3)
    return statistics.median(times)


def evaluate(path: Path, problems: list, samples: int) -> dict:
    """One checkpoint's entry of RESULTS."""
    model, config, norm, card = load_checkpoint(path)
    if config.space != Space.POLYNOMIAL:
        raise ValueError(f"{path}: a {config.space} model; the scaling curve is the polynomial prior's")
    schedule = cosine_schedule(config.T)
    free = total = 0
    for k, p in enumerate(tqdm(problems, desc=f"{path.name} unguided", unit="problem")):
        x = sample_prior(
            model, schedule, norm, samples, p.scene.start, p.scene.goal.joints, torch.Generator().manual_seed(k)
        )
        with ExactChecker(p.scene) as checker:
            free += sum(checker.check_path(q).valid for q in decode(x.double(), config.space).numpy())
        total += samples
    options = Options(checkpoints={Space.POLYNOMIAL: path})
    planner = get_planner("gpd")
    solved = 0
    for k, p in enumerate(tqdm(problems, desc=f"{path.name} gpd", unit="problem")):
        (record,) = run_problem(p, [planner], dataclasses.replace(options, seed=k))
        solved += record.success
    return {
        "checkpoint": checkpoint_id(path),
        "parameters": parameter_count(model),
        "base": config.base,
        "mults": list(config.mults),
        "trajectories": card["data"]["trajectories"],
        "data": Path(card["data"]["path"]).name,  # the data set's folder: one curve per data set and size
        "families": card["data"]["families"],
        "steps": card["steps"],
        "train_seconds": card["train_seconds"],
        "final_loss": card["final_loss"],
        "problems": len(problems),
        "unguided_free": free,
        "unguided_samples": total,
        "gpd_solved": solved,
        "unet_ms_32": unet_milliseconds(model, 32),
        "unet_ms_224": unet_milliseconds(model, 224),
        "date": datetime.date.today().isoformat(),
    }


def read_results() -> list[dict]:
    return json.loads(RESULTS.read_text())["entries"] if RESULTS.exists() else []


def plot(entries: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    panels = (("unguided_free", "unguided_samples", "unguided samples collision-free (%)"),)
    panels += (("gpd_solved", "problems", "gpd success on validation problems (%)"),)
    for ax, (hits, of, title) in zip(axes, panels, strict=True):
        for size, data in sorted({(e["parameters"], e["data"]) for e in entries}):
            rows = [e for e in entries if (e["parameters"], e["data"]) == (size, data)]
            rows.sort(key=lambda e: e["trajectories"])
            x = [e["trajectories"] / 1e3 for e in rows]
            y = [100 * e[hits] / e[of] for e in rows]
            bounds = [wilson(e[hits], e[of]) for e in rows]
            low = [v - 100 * b[0] for v, b in zip(y, bounds, strict=True)]
            high = [100 * b[1] - v for v, b in zip(y, bounds, strict=True)]
            label = f"{size / 1e3:.0f} k parameters, {data}"
            ax.errorbar(x, y, yerr=[low, high], marker="o", capsize=3, label=label)
        ax.set_xlabel("training trajectories (thousands)")
        ax.set_title(title)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.savefig(out, dpi=110)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    ev = commands.add_parser("evaluate")
    ev.add_argument("checkpoints", nargs="+", type=Path)
    ev.add_argument("--samples", type=int, default=32)
    pl = commands.add_parser("plot")
    for command in (ev, pl):
        command.add_argument("--per-family", type=int, default=10, help="validation problems per family")
    args = parser.parse_args()
    torch.set_num_threads(1)
    entries, problems = read_results(), validation_problems(args.per_family)
    if args.command == "evaluate":
        for path in args.checkpoints:
            if any(e["checkpoint"] == checkpoint_id(path) and e["problems"] == len(problems) for e in entries):
                print(f"{path}: already in {RESULTS} on these {len(problems)} problems")
                continue
            entries.append(evaluate(path, problems, args.samples))
            RESULTS.write_text(json.dumps({"entries": entries}, indent=1) + "\n")  # after each: nothing lost
            e = entries[-1]
            print(
                f"{path}: unguided {e['unguided_free']}/{e['unguided_samples']}, "
                f"gpd {e['gpd_solved']}/{e['problems']}, "
                f"UNet {e['unet_ms_32']:.2f} / {e['unet_ms_224']:.2f} ms per step at 32 / 224 samples"
            )
    plot([e for e in entries if e["problems"] == len(problems)], PICTURE)
    print(f"wrote {PICTURE}")


if __name__ == "__main__":
    main()
