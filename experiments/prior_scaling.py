"""The prior's scaling curve: per trained prior, its unguided collision-free sample rate and gpd's success on
the validation problems, and its UNet's time per step; then the plot docs/prior_scaling.png.

    python experiments/prior_scaling.py evaluate CHECKPOINT [CHECKPOINT ...] [--per-family 10] [--samples 32] [--again]
    python experiments/prior_scaling.py time CHECKPOINT [CHECKPOINT ...]
    python experiments/prior_scaling.py plot [--per-family 10]

``evaluate`` adds one entry per checkpoint to docs/prior_scaling.json (a checkpoint already there, by
name and content, on the same problems, is skipped; one whose entry predates the shipped sampler's figure
is evaluated again, as is any with ``--again``), on the first ``--per-family`` problems of each family
of scenes/validation:

- **unguided**: the share of the prior's own samples (no guidance, seed k on problem k) that pybullet passes
  along the whole densified path;
- **gpd**: gpd's success with this prior (bench's verdict; problem k of the list planned with seed k), with
  the plain sampler (``PLAIN``: one guidance step per denoising step, no refinement, which shows the prior
  most directly) and with the shipped sampler's defaults (``Options()``: refinement on), each with its
  median denoising time (CPU clock, one thread);
- **UNet ms per step** at 32 and 224 samples on the fast inference path, one thread, CPU clock, the median
  of 50 calls.

``time`` times the UNets of the checkpoints named, in turns, and puts the figures in their entries: so the
sizes' times compare on one machine at one moment. ``plot`` draws both rates against the number of training
trajectories, one line per model size and data set (open markers: gpd with the shipped sampler), with 95 %
Wilson intervals, against model size, and against training steps for a model trained for longer. Nothing
here reads a benchmark set: the validation problems exist for choosing models.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import statistics
import time
from collections import defaultdict
from pathlib import Path

import torch
from tqdm import tqdm

from gpd_viz.bench import checkpoint_id, run_problem, wilson
from gpd_viz.clock import Clock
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
# The sampler that the first entries were measured with; entries that name no levers ran with it.
PLAIN = {"late_updates": 1, "refine_steps": 0}
SHIPPED = {"late_updates": Options.late_updates, "refine_steps": Options.refine_steps}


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
    free_by_set: dict[str, int] = defaultdict(int)
    any_free_by_set: dict[str, int] = defaultdict(int)  # problems with a free sample: what pd can find at best
    for k, p in enumerate(tqdm(problems, desc=f"{path.name} unguided", unit="problem")):
        x = sample_prior(
            model, schedule, norm, samples, p.scene.start, p.scene.goal.joints, torch.Generator().manual_seed(k)
        )
        with ExactChecker(p.scene) as checker:
            free = sum(checker.check_path(q).valid for q in decode(x.double(), config.space).numpy())
        free_by_set[p.set] += free
        any_free_by_set[p.set] += free > 0
    free, total = sum(free_by_set.values()), samples * len(problems)
    plain, shipped = gpd_runs(path, problems, PLAIN), gpd_runs(path, problems, SHIPPED)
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
        "unguided_free_by_set": dict(free_by_set),  # of samples x that set's problems
        "unguided_any_free_by_set": dict(any_free_by_set),  # of that set's problems
        "gpd_solved": sum(plain[0].values()),
        "gpd_solved_by_set": plain[0],
        "gpd_denoise_s": plain[1],
        "gpd_shipped_solved": sum(shipped[0].values()),
        "gpd_shipped_solved_by_set": shipped[0],
        "gpd_shipped_denoise_s": shipped[1],
        "gpd_shipped_levers": SHIPPED,
        "unet_ms_32": unet_milliseconds(model, 32),
        "unet_ms_224": unet_milliseconds(model, 224),
        "date": datetime.date.today().isoformat(),
    }


def unet_side_by_side(paths: list[Path], rounds: int = 5) -> dict[str, tuple[float, float]]:
    """Each checkpoint's UNet ms per step at 32 and 224 samples, by checkpoint id, timed in turns (``rounds``
    rounds of 10 calls each, the median of the rounds) so that a busy machine slows every size alike."""
    models = {checkpoint_id(path): load_checkpoint(path)[0] for path in paths}
    times = {name: ([], []) for name in models}
    for _ in range(rounds):
        for name, model in models.items():
            for batch, kept in zip((32, 224), times[name], strict=True):
                kept.append(unet_milliseconds(model, batch, calls=10))
    return {name: (statistics.median(a), statistics.median(b)) for name, (a, b) in times.items()}


def gpd_runs(path: Path, problems: list, levers: dict) -> tuple[dict[str, int], float]:
    """How many of ``problems`` gpd solves with the prior at ``path`` and the sampler's ``levers``, per problem
    set, and its median denoising time (CPU s, one thread)."""
    options = Options(checkpoints={Space.POLYNOMIAL: path}, clock=Clock.CPU, **levers)
    planner = get_planner("gpd")
    records = []
    desc = f"{path.name} gpd {levers['late_updates']}/{levers['refine_steps']}"
    for k, p in enumerate(tqdm(problems, desc=desc, unit="problem")):
        records += run_problem(p, [planner], dataclasses.replace(options, seed=k))
    solved = {p.set: 0 for p in problems}
    for p, r in zip(problems, records, strict=True):
        solved[p.set] += r.success
    return solved, statistics.median(r.time_denoise_s for r in records)


def read_results() -> list[dict]:
    return json.loads(RESULTS.read_text())["entries"] if RESULTS.exists() else []


def write_results(entries: list[dict]) -> None:
    RESULTS.write_text(json.dumps({"entries": entries}, indent=1) + "\n")


def _same(entries: list[dict], path: Path, problems: list) -> list[dict]:
    """The entries of the checkpoint at ``path`` on these problems."""
    name = checkpoint_id(path)  # hashes the file: once, not per entry
    return [e for e in entries if e["checkpoint"] == name and e["problems"] == len(problems)]


def plot(entries: list[dict], out: Path) -> None:
    """Both rates against data size (one line per model size and data set, at the sweep's budget: each line's
    fewest steps), against model size (at the most trajectories that more than one size was trained on) and
    against training steps (one line per model trained for more than one budget on the same data)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 2, figsize=(10, 11), constrained_layout=True)
    panels = (("unguided_free", "unguided samples collision-free (%)"), ("gpd_solved", "gpd success, validation (%)"))
    runs = defaultdict(list)  # (size, data set, trajectories) -> its entries, one per training budget
    for e in entries:
        runs[e["parameters"], e["data"], e["trajectories"]].append(e)
    budget = [min(rows, key=_steps) for rows in runs.values()]
    lines = sorted({(e["parameters"], e["data"]) for e in budget})
    sizes_at = defaultdict(set)  # (data set, trajectories) -> the model sizes trained on that many
    for e in budget:
        sizes_at[e["trajectories"], e["data"]].add(e["parameters"])
    sized = [key for key, sizes in sizes_at.items() if len(sizes) > 1]
    longer = sorted(key for key, rows in runs.items() if len(rows) > 1)
    for (hits, title), (by_data, by_size, by_steps) in zip(panels, axes.T, strict=True):
        for (size, data), color in zip(lines, COLORS):
            rows = sorted((e for e in budget if (e["parameters"], e["data"]) == (size, data)), key=_trajectories)
            _curve(by_data, rows, _trajectories, hits, color, f"{size / 1e3:.0f} k parameters, {data}")
        if sized:
            n, data = max(sized)
            rows = sorted((e for e in budget if (e["trajectories"], e["data"]) == (n, data)), key=_parameters)
            _curve(by_size, rows, _parameters, hits, "k", f"{n / 1e3:.0f} k trajectories, {data}")
        for (size, data, n), color in zip(longer, COLORS):
            label = f"{size / 1e3:.0f} k parameters, {n / 1e3:.0f} k {data}"
            _curve(by_steps, sorted(runs[size, data, n], key=_steps), _steps, hits, color, label)
        by_data.set_xlabel("training trajectories (thousands)")
        by_size.set_xlabel("parameters (thousands)")
        by_steps.set_xlabel("training steps (thousands)")
        for ax in (by_data, by_size, by_steps):
            ax.set_title(title)
            ax.set_xscale("log")
            ticks = sorted({round(x) for line in ax.get_lines() for x in line.get_xdata()})
            ax.set_xticks(ticks, [str(t) for t in ticks])
            ax.minorticks_off()
            ax.set_ylim(0, 100)
            ax.grid(alpha=0.3)
            if ax.has_data():
                ax.legend(fontsize=8)
    fig.suptitle("filled: plain sampler; open: shipped sampler (refinement); bars: 95 % Wilson intervals", fontsize=9)
    fig.savefig(out, dpi=110)


COLORS = [f"C{i}" for i in range(10)]


def _trajectories(e: dict) -> float:
    return e["trajectories"] / 1e3


def _parameters(e: dict) -> float:
    return e["parameters"] / 1e3


def _steps(e: dict) -> float:
    return e["steps"] / 1e3


def _curve(ax, rows: list[dict], x_of, hits: str, color: str, label: str) -> None:
    """``100 * hits / of`` of ``rows`` against ``x_of``, with 95 % Wilson intervals; for gpd also the shipped
    sampler's figure, open markers, where an entry has one."""
    of = "unguided_samples" if hits == "unguided_free" else "problems"
    series = [(hits, "o", color, label)]
    if hits == "gpd_solved":
        series.append(("gpd_shipped_solved", "s", "none", None))
    for key, marker, face, name in series:
        kept = [e for e in rows if key in e]
        if not kept:
            continue
        x, y = [x_of(e) for e in kept], [100 * e[key] / e[of] for e in kept]
        bounds = [wilson(e[key], e[of]) for e in kept]
        low = [v - 100 * lo for v, (lo, _) in zip(y, bounds, strict=True)]
        high = [100 * hi - v for v, (_, hi) in zip(y, bounds, strict=True)]
        style = {"marker": marker, "markerfacecolor": face, "capsize": 3, "label": name}
        ax.errorbar(x, y, yerr=[low, high], color=color, **style)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    ev = commands.add_parser("evaluate")
    ev.add_argument("checkpoints", nargs="+", type=Path)
    ev.add_argument("--samples", type=int, default=32)
    ev.add_argument("--again", action="store_true", help="evaluate a checkpoint already in the results again")
    ti = commands.add_parser("time", help="time the UNets of these checkpoints in turns, into their entries")
    ti.add_argument("checkpoints", nargs="+", type=Path)
    pl = commands.add_parser("plot")
    for command in (ev, ti, pl):
        command.add_argument("--per-family", type=int, default=10, help="validation problems per family")
    args = parser.parse_args()
    torch.set_num_threads(1)
    problems = validation_problems(args.per_family)
    if args.command == "evaluate":
        for path in args.checkpoints:
            done = any(e.get("gpd_shipped_levers") == SHIPPED for e in _same(read_results(), path, problems))
            if done and not args.again:
                print(f"{path}: already in {RESULTS} on these {len(problems)} problems")
                continue
            e = evaluate(path, problems, args.samples)
            # Read again before writing, so that evaluations running side by side keep each other's entries.
            entries = read_results()
            entries = [old for old in entries if old not in _same(entries, path, problems)] + [e]
            write_results(entries)  # after each: nothing lost
            print(
                f"{path}: unguided {e['unguided_free']}/{e['unguided_samples']}, "
                f"gpd {e['gpd_solved']}/{e['problems']} in {e['gpd_denoise_s']:.2f} s "
                f"(shipped sampler {e['gpd_shipped_solved']} in {e['gpd_shipped_denoise_s']:.2f} s), "
                f"UNet {e['unet_ms_32']:.2f} / {e['unet_ms_224']:.2f} ms per step at 32 / 224 samples"
            )
    if args.command == "time":
        timed = unet_side_by_side(args.checkpoints)
        entries = read_results()
        for e in entries:
            if e["checkpoint"] in timed:
                e["unet_ms_32"], e["unet_ms_224"] = timed[e["checkpoint"]]
                e["unet_timed_with"] = sorted(timed)
        write_results(entries)
        for name, (a, b) in timed.items():
            print(f"{name}: UNet {a:.2f} / {b:.2f} ms per step at 32 / 224 samples")
    entries = read_results()
    plot([e for e in entries if e["problems"] == len(problems)], PICTURE)
    print(f"wrote {PICTURE}")


if __name__ == "__main__":
    main()
