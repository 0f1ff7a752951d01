"""Subprocess mode against in-process stepping: joint env steps per second of ``make_ma_vec_env(num_cpus=k)``.

The same env, 8 copies, pre-sampled random actions; each round steps every mode once, in turn (interleaved, so
noise hits all alike); the table gives medians of rounds and the median of per-round ratios against in-process
(``num_cpus=0``). Wall clock: what subprocesses buy is parallelism. Workers get ``n_envs / num_cpus`` copies each.

    python scripts/bench_subproc.py                                      # Humanoid 9|8, Hopper 3x1, Ant 4x2; 2 workers
    python scripts/bench_subproc.py --cpus 2 3 4 --envs MaMuJoCo-Humanoid-9_8 --rounds 5

Target (throughput issue): on 2 cores, ``num_cpus=2`` steps Humanoid 9|8 >= 1.3x faster than in process.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
from gymnasium import spaces

from sb3_ma3po import make_ma_vec_env
from sb3_ma3po.experiments.cli import known_env_id, positive_int


def steps_per_second(env_id: str, num_cpus: int, n_envs: int, steps: int, seed: int) -> float:
    vec_env = make_ma_vec_env(env_id, n_envs=n_envs, seed=seed, num_cpus=num_cpus)
    rng = np.random.default_rng(seed)
    action_space = vec_env.action_space
    assert isinstance(action_space, spaces.Box)  # an agent's box (the only action space the package supports)
    low, high = action_space.low, action_space.high
    actions = rng.uniform(low, high, size=(steps, vec_env.num_envs, action_space.shape[0])).astype(np.float32)
    vec_env.reset()
    for t in range(20):  # warm-up: worker start-up, first resets
        vec_env.step(actions[t])
    start = time.perf_counter()
    for t in range(steps):
        vec_env.step(actions[t])
    elapsed = time.perf_counter() - start
    vec_env.close()
    return steps * n_envs / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument(
        "--envs", nargs="+", type=known_env_id, default=["MaMuJoCo-Humanoid-9_8", "MaMuJoCo-Hopper-3x1", "MaMuJoCo-Ant-4x2"]
    )
    parser.add_argument("--cpus", nargs="+", type=int, default=[2], help="num_cpus values to compare with 0")
    parser.add_argument("--n-envs", type=positive_int, default=8)
    parser.add_argument("--steps", type=positive_int, default=500, help="VecEnv steps per measurement")
    parser.add_argument("--rounds", type=positive_int, default=5)
    args = parser.parse_args()
    load = os.getloadavg()[0]
    print(f"n_envs={args.n_envs} steps={args.steps} rounds={args.rounds}, {os.cpu_count()} cores, load {load:.1f}\n")
    print("| env | num_cpus | joint steps/s | vs in process |")
    print("|---|---|---|---|")
    for env_id in args.envs:
        modes = [0, *args.cpus]
        results: dict[int, list[float]] = {m: [] for m in modes}
        for round_ in range(args.rounds):
            for mode in modes if round_ % 2 == 0 else reversed(modes):
                results[mode].append(steps_per_second(env_id, mode, args.n_envs, args.steps, round_))
        for mode in modes:
            ratio = np.median([a / b for a, b in zip(results[mode], results[0])])
            print(f"| {env_id} | {mode} | {np.median(results[mode]):.0f} | {ratio:.2f} |", flush=True)


if __name__ == "__main__":
    main()
