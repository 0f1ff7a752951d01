"""End-to-end training throughput of MA3PO, MAPPO and SB3's PPO (parameter-shared IPPO), in one invocation.

All train on the same ``make_ma_vec_env`` env with the same ``n_steps``, ``n_epochs`` and networks (one
hidden layer of 64 ReLU units, the thesis' size). Figures are joint env steps per second (one step of one
env copy, all agents), end to end, split into rollout and training time. Each round trains every
algorithm once, one after the other; ratios are medians of per-round ratios (noise hits all alike).

``batch_size`` means joint transitions for MA3PO/MAPPO (a minibatch of 64 holds 64 * n_agents agent
samples) but agent rows for SB3's PPO, so PPO runs twice: with the literal same number (``batch_size``
rows: n_agents times more, smaller minibatches) and with ``batch_size * n_agents`` rows (the same agent
samples per minibatch and the same number of gradient steps: the like-for-like comparison, which the
target refers to).

    python scripts/bench_algos.py                                   # Hopper 3x1 and predator-prey
    python scripts/bench_algos.py --envs PredatorPrey-3a --rounds 5 --iterations 4

The off-policy baselines (``--algos maddpg facmaddpg covdn comix``) run with one gradient step of 100
joint transitions per env step of every copy (FACMAC's MaMuJoCo rate per copy) and two hidden layers of 64.

Targets (issue 3): MA3PO >= 0.85x MAPPO; MAPPO >= 1.0x PPO (same minibatches).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from stable_baselines3 import PPO
from torch import nn

from sb3_ma3po import COMIX, COVDN, MA3PO, MADDPG, MAPPO, FacMADDPG, make_ma_vec_env

OFF_POLICY = {"maddpg": MADDPG, "facmaddpg": FacMADDPG, "covdn": COVDN, "comix": COMIX}


def timed(model: Any) -> dict[str, float]:
    """Wrap the model's ``collect_rollouts`` and ``train`` to add up their wall time."""
    clock = {"rollout": 0.0, "train": 0.0}

    def wrap(name: str, key: str) -> None:
        method: Callable = getattr(model, name)

        def timed_method(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                clock[key] += time.perf_counter() - start

        setattr(model, name, timed_method)

    wrap("collect_rollouts", "rollout")
    wrap("train", "train")
    return clock


def run(algo: str, env_id: str, args: argparse.Namespace, seed: int) -> dict[str, float]:
    env = make_ma_vec_env(env_id, n_envs=args.n_envs, seed=seed)
    n_agents = env.n_agents
    common = dict(n_steps=args.n_steps, n_epochs=args.n_epochs, seed=seed, device="cpu", verbose=0)
    joint_steps = args.iterations * args.n_steps * args.n_envs
    if algo in ("ma3po", "mappo"):
        cls = MA3PO if algo == "ma3po" else MAPPO
        model = cls("MlpPolicy", env, batch_size=args.batch_size, policy_kwargs=dict(net_arch=[64]), **common)
        total_timesteps = joint_steps
    elif algo in OFF_POLICY:
        # One gradient step (batch 100, FACMAC's MaMuJoCo setting) per env step of every copy, from the start.
        model = OFF_POLICY[algo](
            "MlpPolicy", env, learning_starts=0, batch_size=100, buffer_size=100_000, train_freq=1, gradient_steps=1,
            policy_kwargs=dict(net_arch=[64, 64]), seed=seed, device="cpu",
        )  # fmt: skip
        total_timesteps = joint_steps
    else:
        rows = args.batch_size if algo == "ppo-literal" else args.batch_size * n_agents
        model = PPO(
            "MlpPolicy",
            env,
            batch_size=rows,
            policy_kwargs=dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU),
            **common,
        )
        total_timesteps = joint_steps * n_agents  # SB3 counts rows
    clock = timed(model)
    start = time.perf_counter()
    model.learn(total_timesteps)
    elapsed = time.perf_counter() - start
    env.close()
    return {"total": joint_steps / elapsed, "rollout": clock["rollout"], "train": clock["train"], "elapsed": elapsed}


ALGOS = ("ma3po", "mappo", "ppo-same-minibatches", "ppo-literal", *OFF_POLICY)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=["MaMuJoCo-Hopper-3x1", "PredatorPrey-3a"])
    parser.add_argument("--algos", nargs="+", default=["ma3po", "mappo", "ppo-same-minibatches", "ppo-literal"], choices=ALGOS)
    parser.add_argument("--n-envs", type=int, default=8)
    parser.add_argument("--n-steps", type=int, default=512)
    parser.add_argument("--batch-size", type=int, default=64, help="joint transitions (x n_agents rows for PPO)")
    parser.add_argument("--n-epochs", type=int, default=10)
    parser.add_argument("--iterations", type=int, default=3, help="rollout + train iterations per timed run")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    print(
        f"n_envs={args.n_envs} n_steps={args.n_steps} batch_size={args.batch_size} n_epochs={args.n_epochs} "
        f"iterations={args.iterations} rounds={args.rounds}\n"
    )
    print("| env | algorithm | joint steps/s | rollout s | train s | vs MAPPO | vs PPO (same minibatches) | vs MA3PO |")
    print("|---|---|---|---|---|---|---|---|")
    for env_id in args.envs:
        results: dict[str, list[dict[str, float]]] = {algo: [] for algo in args.algos}
        for round_ in range(args.rounds):
            for algo in args.algos:
                results[algo].append(run(algo, env_id, args, args.seed + round_))

        def ratio(algo: str, baseline: str, results: dict[str, list[dict[str, float]]] = results) -> str:
            if baseline not in results:
                return "-"
            per_round = [a["total"] / b["total"] for a, b in zip(results[algo], results[baseline])]
            return f"{np.median(per_round):.2f}"

        for algo in args.algos:
            runs = results[algo]
            print(
                f"| {env_id} | {algo} | {np.median([r['total'] for r in runs]):.0f} "
                f"| {np.median([r['rollout'] for r in runs]):.1f} | {np.median([r['train'] for r in runs]):.1f} "
                f"| {ratio(algo, 'mappo')} | {ratio(algo, 'ppo-same-minibatches')} | {ratio(algo, 'ma3po')} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
