"""How each kept checkpoint of a run does from fresh starts: the share of its episodes that end (a fall) within
the first ``--max-steps`` steps, next to the run's own training record at that step.

    python scripts/run_experiments.py --algos mappo --envs MaMuJoCo-Hopper-3x1:observe_state=True --seeds 7 \\
        --n-timesteps 880000 --eval-freq 100000 --checkpoint-freq 4096 --keep-checkpoints --results results/replay
    python scripts/start_survival.py --run "results/replay/mappo__MaMuJoCo-Hopper-3x1:observe_state=True__seed7" \\
        --from 700000

A run whose training return collapses in one iteration (episodes of a few steps after every reset) has lost how to
start: this measures, checkpoint by checkpoint, when that began. Each checkpoint's policy acts as in training
(sampled actions) on ``--episodes`` copies of the run's evaluation env, with the checkpoint's observation
statistics frozen; each copy's first episode is followed for ``--max-steps`` steps. The same env seeds and the same
torch seed for every checkpoint, so the checkpoints are compared from the same starts. Prints per checkpoint: the
share that ended within ``--max-steps``, their median length, the mean return over the steps followed, and from
the run's ``iterations.csv`` the approximate KL of the policy phase that followed the checkpoint and the training
return then (``return_mean_100``). ``--stats-of STEPS`` gives every checkpoint's policy the observation statistics
of the checkpoint at STEPS instead of its own, to tell a change of the policy from a drift of the statistics.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch as th

from sb3_ma3po.experiments.plots import _read_csv
from sb3_ma3po.experiments.replay import start_falls
from sb3_ma3po.experiments.runner import kept_checkpoints, load_run_model


def main(argv: list[str] | None = None) -> list[dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--run", required=True, help="a run folder with kept checkpoints (--keep-checkpoints)")
    parser.add_argument("--from", dest="start", type=int, default=0, help="the first joint step to read (0)")
    parser.add_argument("--to", dest="end", type=int, default=None, help="the last joint step to read (all)")
    parser.add_argument("--every", type=int, default=1, help="every k-th kept checkpoint in the range (1)")
    parser.add_argument("--episodes", type=int, default=64, help="fresh starts per checkpoint (64)")
    parser.add_argument("--max-steps", type=int, default=100, help="steps each start is followed for (100)")
    parser.add_argument(
        "--stats-of", type=int, default=None, metavar="STEPS", help="the observation statistics of this kept checkpoint"
    )
    args = parser.parse_args(argv)
    for name in ("every", "episodes", "max_steps"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    run = Path(args.run)
    if not (run / "config.json").is_file():
        parser.error(f"--run {run}: not a run folder of the experiment runner (no config.json there)")
    every_kept = kept_checkpoints(run)
    kept = {
        steps: files for steps, files in every_kept.items() if steps >= args.start and (args.end is None or steps <= args.end)
    }
    if not kept:
        parser.error(f"--run {run}: no kept checkpoint between {args.start} and {args.end} (run with --keep-checkpoints)")
    if args.stats_of is not None and args.stats_of not in every_kept:
        parser.error(f"--stats-of {args.stats_of}: no kept checkpoint at that step; kept: {list(every_kept)}")
    fixed_stats = every_kept[args.stats_of][1] if args.stats_of is not None else None
    th.set_num_threads(1)
    iterations = _read_csv(run / "iterations.csv")
    results = []
    print(
        f"{'joint steps':>11s} {'ended':>6s} {'median length':>13s} {'return':>7s} {'next phase KL':>13s} {'return_100':>10s}"
    )
    for steps, (model_path, stats) in list(kept.items())[:: args.every]:
        model, train_env, manager = load_run_model(run, model_path, fixed_stats or stats, n_envs=1)
        lengths, returns = start_falls(model, manager, train_env, args.episodes, args.max_steps)
        train_env.close()
        ended = lengths < args.max_steps
        after = int(np.searchsorted(iterations["joint_steps"], steps, side="right"))  # the first iteration past it
        found_after = after < len(iterations["joint_steps"])
        row = {
            "joint_steps": steps,
            "ended": float(ended.mean()),
            "median_length": float(np.median(lengths[ended])) if ended.any() else float("nan"),
            "return": float(returns.mean()),
            "next_kl": float(iterations["approx_kl"][after]) if found_after else float("nan"),
            "return_mean_100": float(iterations["return_mean_100"][after]) if found_after else float("nan"),
        }
        results.append(row)
        print(
            f"{steps:>11d} {row['ended']:>6.0%} {row['median_length']:>13.0f} {row['return']:>7.1f} "
            f"{row['next_kl']:>13.4f} {row['return_mean_100']:>10.0f}"
        )
    return results


if __name__ == "__main__":
    main()
