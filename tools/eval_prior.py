"""Unguided prior (PD) on held-out problems: share of collision-free samples, and jerk
of the samples against the expert data.

    python tools/eval_prior.py [--checkpoint checkpoints/gpd_panda.pt] [--per-family 10] [--samples 32]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from gpd_viz import bernstein  # noqa: E402
from gpd_viz.collision import ExactChecker  # noqa: E402
from gpd_viz.data.expert import max_jerk  # noqa: E402
from gpd_viz.diffusion.checkpoint import load_checkpoint  # noqa: E402
from gpd_viz.diffusion.prior import sample_prior  # noqa: E402
from gpd_viz.diffusion.schedule import cosine_schedule  # noqa: E402
from gpd_viz.importers import load_problems  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", default=str(ROOT / "checkpoints" / "gpd_panda.pt"))
    parser.add_argument("--problems", default=str(ROOT / "scenes" / "heldout"))
    parser.add_argument("--data", default=str(ROOT / "data" / "train"), help="expert data, for the jerk comparison")
    parser.add_argument("--per-family", type=int, default=10)
    parser.add_argument("--samples", type=int, default=32)
    args = parser.parse_args()
    torch.set_num_threads(1)
    model, config, norm, card = load_checkpoint(args.checkpoint, expected_space="polynomial")
    schedule = cosine_schedule(config.T)
    by_set: dict[str, list] = {}
    for p in load_problems(args.problems):
        by_set.setdefault(p.set, []).append(p)
    sample_jerk, rows = [], []
    for name, problems in sorted(by_set.items()):
        free = total = 0
        for k, p in enumerate(problems[: args.per_family]):
            alpha = sample_prior(model, schedule, norm, args.samples, p.scene.start, p.scene.goal.joints,
                                 torch.Generator().manual_seed(k))
            with ExactChecker(p.scene) as checker:
                for a in alpha.double():
                    free += checker.check_path(bernstein.decode(a).T.numpy()).valid
                    sample_jerk.append(max_jerk(a.numpy()))
            total += len(alpha)
        rows.append((name, free, total))
        print(f"{name:14s} collision-free samples: {free}/{total} ({free / total:.1%})")
    expert = [max_jerk(a) for path in sorted(Path(args.data).glob("shard_*.npz"))[:20]
              for a in np.load(path)["alpha"].astype(np.float64)]
    print(f"all            collision-free samples: {sum(r[1] for r in rows)}/{sum(r[2] for r in rows)}")
    print(f"max jerk (rad/s^3, unit duration): PD samples median {np.median(sample_jerk):.0f}, "
          f"expert data median {np.median(expert):.0f}")
    print(f"model: {card['data']['trajectories']} trajectories, {card['steps']} steps, loss {card['final_loss']:.4f}")


if __name__ == "__main__":
    main()
