"""Run a grid of algorithms x env ids x seeds as Ray tasks (one CPU each); resumable.

    python scripts/run_experiments.py --algos ma3po mappo ppo --envs PredatorPrey-3a MaMuJoCo-Hopper-3x1 \
        --seeds 0 1 2 --n-timesteps 300000 --results results/
    python scripts/run_experiments.py ... --address auto          # an existing Ray cluster
    python scripts/run_experiments.py ... --status                # where each run stands; nothing runs
    python scripts/plot_results.py --results results/ --out docs/results/

Hyperparameters come from zoo_hyperparams/<algo>.yml (ma3po-unshared: ma3po.yml with share_parameters=False), or
from the <algo>.yml files of another folder with --conf: zoo_hyperparams/thesis (the thesis' values),
zoo_hyperparams/harl (HARL's observation setting, tuned for it); -params overrides them for every run.
Rerunning the same command skips finished runs and resumes interrupted ones from their last checkpoint. SIGTERM or
Ctrl-C stops the grid: every running run writes a checkpoint first, then the script exits with 128 + the signal
number (143 for SIGTERM, 130 for Ctrl-C).
See sb3_ma3po/experiments/runner.py for the files each run writes.
"""

from __future__ import annotations

import argparse
import signal

from rl_zoo3.utils import StoreDict

from sb3_ma3po.experiments.runner import (
    ALGOS,
    HyperparameterFileError,
    OtherRunError,
    UnknownHyperparameterError,
    conf_name,
    grid,
    run_grid,
    status_table,
)
from sb3_ma3po.zoo import interrupts


def at_least(minimum: int):
    def parse(value: str) -> int:
        number = int(value)
        if number < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {number}")
        return number

    return parse


positive = at_least(1)


def main(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["ma3po", "mappo", "ppo"], choices=ALGOS)
    parser.add_argument("--envs", nargs="+", default=["PredatorPrey-3a", "MaMuJoCo-Hopper-3x1"])
    parser.add_argument("--seeds", nargs="+", type=at_least(0), default=[0, 1, 2])
    parser.add_argument("--n-timesteps", type=positive, default=None, help="joint env steps per run (default: the YAML's)")
    parser.add_argument("--checkpoint-freq", type=positive, default=50_000, help="joint env steps between checkpoints")
    parser.add_argument(
        "--keep-checkpoints",
        action="store_true",
        help="keep every checkpoint, as <run>/checkpoints/rl_model_<steps>_steps.zip (default: the latest only)",
    )
    parser.add_argument(
        "--eval-episodes",
        type=at_least(0),
        default=10,
        help="evaluation episodes at the end, deterministic and stochastic (0: none)",
    )
    parser.add_argument(
        "--eval-freq",
        type=at_least(0),
        default=0,
        help="joint env steps between deterministic evaluations during training, to evaluations.csv (0: none)",
    )
    parser.add_argument("--results", default="results", help="the results folder")
    parser.add_argument("--address", default=None, help="Ray cluster address (default: start a local Ray instance)")
    parser.add_argument("--num-cpus", type=positive, default=None, help="CPUs of the local Ray instance (default: all)")
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default={}, help="overrides, key:value")
    parser.add_argument(
        "--conf",
        default=None,
        help="a folder of <algo>.yml files to read the hyperparameters from (default: zoo_hyperparams/; "
        "zoo_hyperparams/thesis: the thesis' values; zoo_hyperparams/harl: HARL's observation setting)",
    )
    parser.add_argument(
        "--status", action="store_true", help="print where each run of the grid stands (from its folder) and exit"
    )
    args = parser.parse_args(argv)
    if args.eval_freq and not args.eval_episodes:
        parser.error("--eval-freq needs --eval-episodes >= 1")
    try:
        specs = grid(
            args.algos,
            args.envs,
            args.seeds,
            n_timesteps=args.n_timesteps,
            checkpoint_freq=args.checkpoint_freq,
            keep_checkpoints=args.keep_checkpoints,
            overrides=args.hyperparams,
            eval_episodes=args.eval_episodes,
            eval_freq=args.eval_freq,
            conf=conf_name(args.conf),
        )
    except UnknownHyperparameterError as error:  # before Ray starts; the message names -params
        parser.error(str(error))
    except HyperparameterFileError as error:  # before Ray starts
        parser.error(f"--conf: {error}")
    except ValueError as error:  # an unknown env id or a malformed env spec, before Ray starts
        parser.error(f"--envs: {error}")
    if args.status:
        print(status_table(specs, args.results))
        return {}
    try:
        outcomes = run_grid(specs, args.results, address=args.address, num_cpus=args.num_cpus)
    except OtherRunError as error:  # a run folder of other hyperparameters, found before anything ran
        parser.error(f"--results {args.results}: {error}")
    except KeyboardInterrupt as stop:  # SIGTERM or Ctrl-C: the running runs have checkpointed
        signum = stop.signum if isinstance(stop, interrupts.Interrupted) else signal.SIGINT
        print(f"Stopped by {signal.Signals(signum).name}: rerun the same command to resume.", flush=True)
        raise SystemExit(interrupts.exit_code(signum)) from None
    failed = [name for name, outcome in outcomes.items() if outcome["status"] == "failed"]
    for name in failed:
        print(f"FAILED {name}: {outcomes[name]['error']}")
    stopped = [name for name, outcome in outcomes.items() if outcome["status"] == "interrupted"]
    if stopped:  # a task's own process was signalled (a scheduler); the others ran on
        print(f"{len(stopped)} run(s) stopped by a signal, each with a checkpoint: rerun the same command to resume them.")
    if failed or stopped:
        raise SystemExit(1)
    return outcomes


if __name__ == "__main__":
    main()
