"""How far MA3PO's intrinsic reward moves the actors' advantage, measured on the final models of finished runs.

    python scripts/advantage_share.py --results results/grid12-harl-ma3po-a --rollouts 4

Training logs the intrinsic reward's share of the proxy *reward*, ``w·std(r_in)/std(r)``
(``train/intrinsic_reward_share``). What the actors follow is the proxy *advantage*, and the share the intrinsic
reward has there, ``std(Â^proxy − Â)/std(Â)`` (``train/intrinsic_advantage_share``), can be much smaller: the
proxy critic predicts the part of ``r_in``'s return that the state determines. Runs of versions before that key
was logged do not have it. This loads each finished MA3PO run's final checkpoint (raw results folders: the
committed ``data/`` copies have no checkpoints), with the env the runner made and its VecNormalize statistics
frozen, collects ``--rollouts`` rollouts with every learning rate 0 (policy, critics and η unchanged; only the
running statistics of the team reward and of the state move), and prints per run the mean over the rollouts of
the reward share, the advantage share and the correlation of the actors' advantage with MAPPO's, and how far any
parameter moved (0: the model was measured, not trained).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

from sb3_ma3po.experiments.plots import run_folders
from sb3_ma3po.experiments.runner import load_finished_run
from sb3_ma3po.ma3po import MA3PO

KEYS = ("intrinsic_reward_share", "intrinsic_advantage_share", "proxy_extrinsic_adv_corr")


class _Logged(BaseCallback):
    """Keeps each iteration's logged diagnostics (recorded by ``train``, read when the next rollout starts)."""

    def __init__(self) -> None:
        super().__init__()
        self.rows: list[dict[str, float]] = []

    def read(self) -> None:
        values = self.model.logger.name_to_value
        if all(f"train/{key}" in values for key in KEYS):
            self.rows.append({key: float(values[f"train/{key}"]) for key in KEYS})
            for key in KEYS:
                del values[f"train/{key}"]

    def _on_rollout_start(self) -> None:
        self.read()

    def _on_step(self) -> bool:
        return True


def measure(folder: Path, rollouts: int) -> dict[str, float]:
    """The mean over ``rollouts`` frozen iterations of :data:`KEYS` for the run in ``folder``."""
    model, env, manager, _ = load_finished_run(folder)
    if not isinstance(model, MA3PO):
        raise ValueError(f"{folder}: not an MA3PO run")
    if isinstance(env, VecNormalize):
        env.training = False  # the observation and return statistics stay those of the end of training
    model.lr_schedule = model.intrinsic_lr_schedule = lambda _: 0.0  # Adam with lr 0 moves nothing
    before = [p.detach().clone() for p in model.policy.parameters()]
    logged = _Logged()
    joint_steps = rollouts * model.n_steps * manager.n_envs  # manager.n_envs: the env copies, not the agent rows
    model.learn(joint_steps, callback=logged, log_interval=None)  # type: ignore[arg-type]  # None: no dumps (SB3 types int)
    logged.read()  # the last iteration's
    env.close()
    moved = max(float((p.detach() - old).abs().max()) for p, old in zip(model.policy.parameters(), before))
    row = {key: float(np.mean([row[key] for row in logged.rows])) for key in KEYS}
    return row | {"rollouts": len(logged.rows), "parameters_moved": moved}


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", nargs="+", required=True, help="raw results folders of scripts/run_experiments.py")
    parser.add_argument("--rollouts", type=int, default=4, help="frozen iterations per run (>= 1)")
    parser.add_argument("--runs", default=None, metavar="PATTERN", help="only run folders matching this shell pattern")
    args = parser.parse_args(argv)
    if args.rollouts < 1:
        parser.error(f"--rollouts must be >= 1, got {args.rollouts}")
    th.set_num_threads(1)  # as the runner's tasks
    found: dict[str, dict[str, float]] = {}
    print("| run | reward share | advantage share | corr(proxy advantage, MAPPO's) | rollouts | parameters moved |")
    print("|---|---|---|---|---|---|")
    for results in args.results:
        if not Path(results).is_dir():
            parser.error(f"--results {results}: not a folder")
        for folder in run_folders(results, args.runs):
            config_path = folder / "config.json"
            if not (folder / "done.json").is_file() or json.loads(config_path.read_text())["algo"] != "ma3po":
                continue
            row = found[f"{Path(results).name}/{folder.name}"] = measure(folder, args.rollouts)
            print(
                f"| {Path(results).name}/{folder.name} | {row['intrinsic_reward_share']:.3f} "
                f"| {row['intrinsic_advantage_share']:.3f} | {row['proxy_extrinsic_adv_corr']:.4f} | {row['rollouts']} "
                f"| {row['parameters_moved']:.2g} |",
                flush=True,
            )
    if not found:
        parser.error(f"--results {' '.join(args.results)}: no finished MA3PO run")
    return found


if __name__ == "__main__":
    main()
