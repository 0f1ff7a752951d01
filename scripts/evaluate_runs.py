"""Evaluate the final models of a results folder's finished runs again, deterministically and stochastically.

    python scripts/evaluate_runs.py --results results/grid13-pp              # runs without a stochastic evaluation
    python scripts/evaluate_runs.py --results results/grid13-pp --all --eval-episodes 100
    python scripts/evaluate_runs.py --results results/grid13-pp-1m --all --runs '*reward_delay=20*'   # one cell

The runner (scripts/run_experiments.py) evaluates each run's final model both ways when it finishes; runs of
older versions have the deterministic evaluation only. This adds the other one to their done.json (written
atomically), from the final checkpoint, with the envs and seeds the runner would use, and prints a table.
Then `python scripts/plot_results.py` shows both.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch as th

from sb3_ma3po.experiments.plots import run_folders
from sb3_ma3po.experiments.runner import evaluate_run


def main(argv: list[str] | None = None) -> dict[str, dict]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", required=True, help="a results folder of scripts/run_experiments.py")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes per evaluation (>= 1)")
    parser.add_argument("--all", action="store_true", help="also runs that have a stochastic evaluation already")
    parser.add_argument("--runs", default=None, metavar="PATTERN", help="only run folders matching this shell pattern")
    args = parser.parse_args(argv)
    if args.eval_episodes < 1:
        parser.error(f"--eval-episodes must be >= 1, got {args.eval_episodes}")
    results = Path(args.results)
    if not results.is_dir():
        parser.error(f"--results {args.results}: not a folder")
    th.set_num_threads(1)  # as the runner's tasks
    evaluated: dict[str, dict] = {}
    print("| run | deterministic eval | stochastic eval |\n|---|---|---|")
    for folder in (p for p in run_folders(results, args.runs) if (p / "done.json").is_file()):
        done = json.loads((folder / "done.json").read_text())
        if "eval_stochastic_return_mean" in done and not args.all:
            continue
        try:
            done = evaluate_run(folder, args.eval_episodes)
        except ValueError as error:  # e.g. a run extended past its done.json and stopped: its model is another one
            print(f"| {folder.name} | skipped: {error} | |", flush=True)
            continue
        evaluated[folder.name] = done
        print(
            f"| {folder.name} | {done['eval_return_mean']:.2f} ± {done['eval_return_std']:.2f} "
            f"| {done['eval_stochastic_return_mean']:.2f} ± {done['eval_stochastic_return_std']:.2f} |",
            flush=True,
        )
    return evaluated


if __name__ == "__main__":
    main()
