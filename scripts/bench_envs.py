"""Throughput of ``make_ma_vec_env`` against the raw PettingZoo parallel env, in one invocation.

All step with pre-sampled random actions; the raw loop resets when the episode ends, the vector envs
auto-reset. Figures are joint env steps per second (one step of one env copy = one joint step, whatever
the number of agents). Each round runs every variant once, one after the other, and a ratio is the median
of the per-round ratios, so machine noise hits both sides alike.

- raw: the stock env, stepped directly (MaMuJoCo: Gymnasium-Robotics' ``mamujoco_v1.parallel_env``;
  predator-prey: :class:`~sb3_ma3po.envs.PredatorPreyEnv`, which has no stock version);
- SuperSuit: what SuperSuit users run today, ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``
  on the stock env (with ``pad_observations_v0`` / ``pad_action_space_v0`` where agent spaces differ,
  and ``render_mode`` set on MaMuJoCo, without which the conversion fails) — none of the fixes;
- make_ma_vec_env: ours.

    python scripts/bench_envs.py                       # every thesis env, n_envs=8
    python scripts/bench_envs.py --envs MaMuJoCo-Hopper-3x1 --n-envs 1 8 --rounds 5
    python scripts/bench_envs.py --num-cpus 2          # also time the subprocess mode

Target (issue 2): wrapped >= 0.8x raw at n_envs=8 on MaMuJoCo-Hopper-3x1 and MaMuJoCo-Humanoid-9_8.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sb3_ma3po import THESIS_ENV_IDS, make_ma_vec_env
from sb3_ma3po.envs import make_parallel_env, parse_mamujoco_id


def stock_env(env_id: str):
    """The env as its own package ships it."""
    if env_id.startswith("MaMuJoCo-"):
        from gymnasium_robotics import mamujoco_v1

        return mamujoco_v1.parallel_env(*parse_mamujoco_id(env_id))
    return make_parallel_env(env_id)


def raw_steps_per_second(env_id: str, n_steps: int, seed: int) -> float:
    env = stock_env(env_id)
    env.reset(seed=seed)
    for agent in env.possible_agents:
        env.action_space(agent).seed(seed)
    actions = [{a: env.action_space(a).sample() for a in env.possible_agents} for _ in range(n_steps)]
    start = time.perf_counter()
    for action in actions:
        env.step(action)
        if not env.agents:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return n_steps / elapsed


def vec_steps_per_second(vec_env, n_envs: int, n_steps: int, seed: int) -> float:
    """Joint steps per second of a row-per-agent VecEnv of ``n_envs`` copies, pre-sampled actions."""
    vec_env.reset()
    vec_env.action_space.seed(seed)
    n_vec_steps = max(1, n_steps // n_envs)
    actions = np.stack(
        [np.stack([vec_env.action_space.sample() for _ in range(vec_env.num_envs)]) for _ in range(n_vec_steps)]
    )
    start = time.perf_counter()
    for action in actions:
        vec_env.step(action)
    elapsed = time.perf_counter() - start
    vec_env.close()
    return n_vec_steps * n_envs / elapsed


def wrapped_steps_per_second(env_id: str, n_envs: int, n_steps: int, seed: int, num_cpus: int) -> float:
    return vec_steps_per_second(make_ma_vec_env(env_id, n_envs=n_envs, seed=seed, num_cpus=num_cpus), n_envs, n_steps, seed)


def supersuit_steps_per_second(env_id: str, n_envs: int, n_steps: int, seed: int) -> float:
    import supersuit as ss

    env = stock_env(env_id)
    env.render_mode = None
    agents = env.possible_agents
    first = agents[0]
    if any(
        env.observation_space(a) != env.observation_space(first) or env.action_space(a) != env.action_space(first)
        for a in agents
    ):
        env = ss.pad_action_space_v0(ss.pad_observations_v0(env))
    vec_env = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), n_envs, base_class="stable_baselines3")
    return vec_steps_per_second(vec_env, n_envs, n_steps, seed)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(THESIS_ENV_IDS))
    parser.add_argument("--n-envs", nargs="+", type=int, default=[8])
    parser.add_argument("--num-cpus", type=int, default=0, help="subprocesses for the wrapped env (0 = in process)")
    parser.add_argument("--steps", type=int, default=4000, help="joint steps per timed run")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-supersuit", action="store_true", help="skip the plain SuperSuit column")
    args = parser.parse_args()

    print(
        f"| env | n_envs | num_cpus | raw steps/s | SuperSuit steps/s | make_ma_vec_env steps/s "
        f"| SuperSuit / raw | **make_ma_vec_env / raw** (median of {args.rounds}) |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for env_id in args.envs:
        for n_envs in args.n_envs:
            raw, plain, ours = [], [], []
            for round_ in range(args.rounds):
                seed = args.seed + round_
                raw.append(raw_steps_per_second(env_id, args.steps, seed))
                if not args.no_supersuit:
                    plain.append(supersuit_steps_per_second(env_id, n_envs, args.steps, seed))
                ours.append(wrapped_steps_per_second(env_id, n_envs, args.steps, seed, args.num_cpus))
            raw_, ours_ = np.array(raw), np.array(ours)
            plain_ = np.array(plain) if plain else np.full_like(raw_, np.nan)
            print(
                f"| {env_id} | {n_envs} | {args.num_cpus} | {np.median(raw_):.0f} | {np.median(plain_):.0f} "
                f"| {np.median(ours_):.0f} | {np.median(plain_ / raw_):.2f} | **{np.median(ours_ / raw_):.2f}** |",
                flush=True,
            )


if __name__ == "__main__":
    main()
