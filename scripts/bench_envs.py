"""Throughput of ``make_ma_vec_env`` against the raw PettingZoo parallel env, in one invocation.

All step with pre-sampled random actions; the raw loop resets when the episode ends, the vector envs
auto-reset. Figures are joint env steps per second (one step of one env copy = one joint step, whatever
the number of agents). Each round runs every variant once, in an order that alternates between rounds,
and a ratio is the median of the per-round ratios, so machine noise hits both sides alike.

- raw: the stock env, stepped directly (MaMuJoCo: Gymnasium-Robotics' ``mamujoco_v1.parallel_env``;
  predator-prey: :class:`~sb3_ma3po.envs.PredatorPreyEnv`, which has no stock version);
- SuperSuit: what SuperSuit users run today, ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``
  on the stock env (with ``pad_observations_v0`` / ``pad_action_space_v0`` where agent spaces differ,
  and ``render_mode`` set on MaMuJoCo, without which the conversion fails) — none of the fixes;
- build_obs: ``make_ma_vec_env`` with our MaMuJoCo env's observation builder switched off, i.e. with
  Gymnasium-Robotics' ``build_obs`` (what the gather replaces; MaMuJoCo only, ``--no-build-obs`` skips it);
- make_ma_vec_env: ours;
- single-agent env: MaMuJoCo only, the gymnasium single-agent env the stock MaMuJoCo env wraps, stepped
  alone with the same actions mapped to its action space: the ceiling of any multi-agent layer on top of
  it (``--no-ceiling`` skips it); ``ceiling / raw`` is the best ratio ``make_ma_vec_env / raw`` could reach.

    python scripts/bench_envs.py                       # every thesis env, n_envs=8
    python scripts/bench_envs.py --envs MaMuJoCo-Hopper-3x1 MaMuJoCo-Ant-4x2 MaMuJoCo-Humanoid-9_8 --rounds 5
    python scripts/bench_envs.py --num-cpus 2          # also time the subprocess mode
    python scripts/bench_envs.py --envs MaMuJoCo-Hopper-3x1 --profile   # where the time goes (cProfile)
    python scripts/bench_envs.py --clock cpu --rounds 7              # CPU time: steadier on a busy machine

On a machine shared with other work, wall-clock rounds swing by 2x; ``--clock cpu`` times this process'
CPU time instead (``time.process_time``: waiting for a core does not count), which is what the stepping
costs, and gives steadier ratios.

``--profile`` runs ``make_ma_vec_env`` under cProfile and prints, per joint step, the time spent inside
each group of files (MuJoCo's ``mj_step``, the single-agent gymnasium env, gymnasium's wrappers, our env
layer, our per-copy pass, numpy) and the top functions. cProfile's own overhead inflates Python-heavy
groups (roughly 1.5-2x here), so read the groups as shares; the unprofiled µs per joint step is printed too.

Targets: issue 2, wrapped >= 0.8x raw at n_envs=8 on Hopper 3x1 and Humanoid 9|8; issue 3 (the vectorised
observation builder), >= 1.5x raw on Hopper 3x1, Ant 4x2 and Humanoid 9|8.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
from collections.abc import Callable

import numpy as np

from sb3_ma3po import THESIS_ENV_IDS, make_ma_vec_env
from sb3_ma3po.envs import make_parallel_env, parse_mamujoco_id

_clock = time.perf_counter  # --clock cpu: time.process_time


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
    start = _clock()
    for action in actions:
        env.step(action)
        if not env.agents:
            env.reset()
    elapsed = _clock() - start
    env.close()
    return n_steps / elapsed


def single_agent_steps_per_second(env_id: str, n_steps: int, seed: int) -> float:
    """The single-agent gymnasium env under the stock MaMuJoCo env, stepped alone (resets at episode ends)."""
    env = stock_env(env_id)
    for agent in env.possible_agents:
        env.action_space(agent).seed(seed)
    actions = [
        env.map_local_actions_to_global_action({a: env.action_space(a).sample() for a in env.possible_agents})
        for _ in range(n_steps)
    ]
    single = env.single_agent_env
    single.reset(seed=seed)
    start = _clock()
    for action in actions:
        _, _, terminated, truncated, _ = single.step(action)
        if terminated or truncated:
            single.reset()
    elapsed = _clock() - start
    env.close()
    return n_steps / elapsed


def presampled_actions(vec_env, n_envs: int, n_steps: int, seed: int) -> np.ndarray:
    vec_env.action_space.seed(seed)
    n_vec_steps = max(1, n_steps // n_envs)
    return np.stack([np.stack([vec_env.action_space.sample() for _ in range(vec_env.num_envs)]) for _ in range(n_vec_steps)])


def vec_steps_per_second(vec_env, n_envs: int, n_steps: int, seed: int) -> float:
    """Joint steps per second of a row-per-agent VecEnv of ``n_envs`` copies, pre-sampled actions."""
    vec_env.reset()
    actions = presampled_actions(vec_env, n_envs, n_steps, seed)
    start = _clock()
    for action in actions:
        vec_env.step(action)
    elapsed = _clock() - start
    vec_env.close()
    return len(actions) * n_envs / elapsed


def without_builder(env_id: str) -> Callable:
    """A factory of our MaMuJoCo env with the observation builder off (Gymnasium-Robotics' build_obs)."""

    def make():
        env = make_parallel_env(env_id)
        env.observation_builder = None
        return env

    return make


def wrapped_steps_per_second(env_id: str, n_envs: int, n_steps: int, seed: int, num_cpus: int, builder: bool = True) -> float:
    env = env_id if builder else without_builder(env_id)
    return vec_steps_per_second(make_ma_vec_env(env, n_envs=n_envs, seed=seed, num_cpus=num_cpus), n_envs, n_steps, seed)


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


# --- profile ----------------------------------------------------------------------------------------
_GROUPS = (  # (group, substring of the profiled function's file or name), first match wins
    ("mujoco mj_step", "mj_step"),
    ("mujoco other", "mujoco._"),
    ("single-agent env (gymnasium/envs/mujoco)", "gymnasium/envs/mujoco/"),
    ("gymnasium wrappers", "gymnasium/wrappers/"),
    ("Gymnasium-Robotics MaMuJoCo", "multiagent_mujoco/"),
    ("our MaMuJoCo env (sb3_ma3po/envs)", "sb3_ma3po/envs/"),
    ("our per-copy pass (sb3_ma3po/common)", "sb3_ma3po/common/"),
    ("numpy (Python and C)", "numpy"),
)


def _group_of(file: str, name: str) -> str:
    where = f"{file}:{name}"
    for group, marker in _GROUPS:
        if marker in where:
            return group
    return "other (builtins, dict/list methods)"


def profile(env_id: str, n_envs: int, n_steps: int, seed: int, top: int) -> None:
    """Print where a joint step of ``make_ma_vec_env`` spends its time (cProfile tottime per joint step)."""
    vec_env = make_ma_vec_env(env_id, n_envs=n_envs, seed=seed)
    vec_env.reset()
    actions = presampled_actions(vec_env, n_envs, n_steps, seed)

    def unprofiled_run() -> float:
        start = _clock()
        for action in actions:
            vec_env.step(action)
        return (_clock() - start) / (len(actions) * n_envs) * 1e6

    before = unprofiled_run()
    profiler = cProfile.Profile()
    profiler.enable()
    for action in actions:
        vec_env.step(action)
    profiler.disable()
    unprofiled = min(before, unprofiled_run())  # the faster of a run before and one after: less machine noise
    vec_env.close()
    joint_steps = len(actions) * n_envs
    stats = pstats.Stats(profiler).stats  # (file, line, name) -> (primitive calls, calls, tottime, cumtime, callers)
    groups: dict[str, float] = {}
    rows = []
    for (file, line, name), (_, calls, tottime, _, _) in stats.items():
        group = _group_of(file, name)
        groups[group] = groups.get(group, 0.0) + tottime
        rows.append((tottime, calls, f"{file.split('site-packages/')[-1].split('/work/main/')[-1]}:{line}({name})"))
    total = sum(groups.values())
    profiled = total / joint_steps * 1e6
    print(f"\n### {env_id}, n_envs={n_envs}: {unprofiled:.0f} µs per joint step unprofiled, {profiled:.0f} profiled\n")
    print("| group | µs per joint step (profiled) | share |\n|---|---|---|")
    for group, seconds in sorted(groups.items(), key=lambda item: -item[1]):
        print(f"| {group} | {seconds / joint_steps * 1e6:.1f} | {seconds / total:.0%} |")
    print("\n| function (tottime) | calls per joint step | µs per joint step |\n|---|---|---|")
    for tottime, calls, where in sorted(rows, reverse=True)[:top]:
        print(f"| `{where}` | {calls / joint_steps:.2f} | {tottime / joint_steps * 1e6:.1f} |")


def _cell(results: dict[str, list[float]], name: str) -> tuple[str, str]:
    """Median steps/s of variant ``name`` and the median of its per-round ratios to raw ("-" if not run)."""
    if name not in results:
        return "-", "-"
    values, raw = np.array(results[name]), np.array(results["raw"])
    return f"{np.median(values):.0f}", f"{np.median(values / raw):.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", default=list(THESIS_ENV_IDS))
    parser.add_argument("--n-envs", nargs="+", type=int, default=[8])
    parser.add_argument("--num-cpus", type=int, default=0, help="subprocesses for the wrapped env (0 = in process)")
    parser.add_argument("--steps", type=int, default=4000, help="joint steps per timed run")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-supersuit", action="store_true", help="skip the plain SuperSuit column")
    parser.add_argument(
        "--no-build-obs", action="store_true", help="skip the column of ours with Gymnasium-Robotics' build_obs"
    )
    parser.add_argument(
        "--clock",
        choices=["wall", "cpu"],
        default="wall",
        help="wall: elapsed time; cpu: this process' CPU time (steadier on a shared machine; in process only)",
    )
    parser.add_argument("--no-ceiling", action="store_true", help="skip the single-agent env column")
    parser.add_argument("--profile", action="store_true", help="instead of timing, profile make_ma_vec_env (cProfile)")
    parser.add_argument("--top", type=int, default=15, help="functions listed by --profile")
    args = parser.parse_args()
    if args.clock == "cpu":
        if args.num_cpus > 1:
            parser.error("--clock cpu measures this process only; the subprocesses of --num-cpus would not count")
        global _clock
        _clock = time.process_time

    if args.profile:
        for env_id in args.envs:
            for n_envs in args.n_envs:
                profile(env_id, n_envs, args.steps, args.seed, args.top)
        return

    print(
        "| env | n_envs | num_cpus | raw steps/s | SuperSuit steps/s | ours with build_obs steps/s | make_ma_vec_env steps/s "
        "| single-agent env steps/s | SuperSuit / raw | build_obs / raw "
        f"| **make_ma_vec_env / raw** (median of {args.rounds}) | ceiling / raw |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for env_id in args.envs:
        mamujoco = env_id.startswith("MaMuJoCo-")
        for n_envs in args.n_envs:
            variants: dict[str, Callable[[int], float]] = {
                "raw": lambda seed, e=env_id: raw_steps_per_second(e, args.steps, seed),
                "ours": lambda seed, e=env_id, n=n_envs: wrapped_steps_per_second(e, n, args.steps, seed, args.num_cpus),
            }
            if not args.no_supersuit:
                variants["supersuit"] = lambda seed, e=env_id, n=n_envs: supersuit_steps_per_second(e, n, args.steps, seed)
            if mamujoco and not args.no_build_obs:
                variants["build_obs"] = lambda seed, e=env_id, n=n_envs: wrapped_steps_per_second(
                    e, n, args.steps, seed, args.num_cpus, builder=False
                )
            if mamujoco and not args.no_ceiling:
                variants["single"] = lambda seed, e=env_id: single_agent_steps_per_second(e, args.steps, seed)
            results: dict[str, list[float]] = {name: [] for name in variants}
            names = list(variants)
            for round_ in range(args.rounds):
                seed = args.seed + round_
                for name in names if round_ % 2 == 0 else names[::-1]:
                    results[name].append(variants[name](seed))
            (plain, plain_ratio), (stock_obs, stock_obs_ratio) = _cell(results, "supersuit"), _cell(results, "build_obs")
            (ours, ours_ratio), (single, single_ratio) = _cell(results, "ours"), _cell(results, "single")
            print(
                f"| {env_id} | {n_envs} | {args.num_cpus} | {np.median(results['raw']):.0f} | {plain} | {stock_obs} | {ours} "
                f"| {single} | {plain_ratio} | {stock_obs_ratio} | **{ours_ratio}** | {single_ratio} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
