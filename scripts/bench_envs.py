"""Throughput of ``make_ma_vec_env`` against the raw PettingZoo parallel env, in one invocation.

All step ``n_envs`` copies (8 by default) in this process with pre-sampled random actions; the raw loops
step their copies one after the other and reset a copy when its episode ends, the vector envs
auto-reset. Figures are joint env steps per second (one step of one env copy = one joint step, whatever
the number of agents). Each round builds every variant, then steps them in turns of ``--chunk`` joint
steps (400) until each has done ``--steps`` (4000), the order reversed every other round, so that a change
of the machine's load hits every variant alike; a ratio is the median over rounds of the round's ratio.

- raw: the stock env, stepped directly (MaMuJoCo: Gymnasium-Robotics' ``mamujoco_v1.parallel_env``;
  predator-prey: :class:`~sb3_ma3po.envs.PredatorPreyEnv`, which has no stock version), ``n_envs`` copies
  (``--raw-copies 1``: one env stepped ``n_envs`` times as often, what this script measured before);
- SuperSuit: what SuperSuit users run today, ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1``
  on the stock env (with ``pad_observations_v0`` / ``pad_action_space_v0`` where agent spaces differ,
  and ``render_mode`` set on MaMuJoCo, without which the conversion fails) — none of the fixes;
- build_obs: ``make_ma_vec_env`` with our MaMuJoCo env's observation builder switched off, i.e. with
  Gymnasium-Robotics' ``build_obs`` (what the gather replaces; MaMuJoCo only, ``--no-build-obs`` skips it);
- gymnasium step: ``make_ma_vec_env`` with the single-agent robot's fast step switched off, i.e. with
  gymnasium's own ``step`` under its wrappers (what :mod:`sb3_ma3po.envs.mamujoco_single_agent` replaces;
  MaMuJoCo only, ``--no-gymnasium-step`` skips it);
- make_ma_vec_env: ours;
- single-agent env: MaMuJoCo only, the gymnasium single-agent env the stock MaMuJoCo env wraps, stepped
  alone with the same actions mapped to its action space: the ceiling of any multi-agent layer on top of
  it; ``ceiling / raw`` is the best ratio ``make_ma_vec_env / raw`` could reach with gymnasium's step;
- fast single-agent step: the same with our exact fast step of that env (where the robot has one; the
  ceiling of ``make_ma_vec_env``); ``--no-ceiling`` skips both.

    python scripts/bench_envs.py                       # every thesis env, n_envs=8
    python scripts/bench_envs.py --envs MaMuJoCo-Hopper-3x1 MaMuJoCo-Ant-4x2 MaMuJoCo-Humanoid-9_8 --rounds 7 --clock cpu
    python scripts/bench_envs.py --num-cpus 2          # also time the subprocess mode
    python scripts/bench_envs.py --envs MaMuJoCo-Hopper-3x1 --profile   # where the time goes (cProfile)

On a machine shared with other work, wall-clock rounds swing by 2x; ``--clock cpu`` times this process'
CPU time instead (``time.process_time``: waiting for a core does not count), which is what the stepping
costs, and gives steadier ratios.

``--profile`` runs ``make_ma_vec_env`` under cProfile and prints, per joint step, the time spent inside
each group of files (MuJoCo's ``mj_step``, the single-agent gymnasium env, our fast step of it, gymnasium's
wrappers, our env layer, our per-copy pass, numpy) and the top functions. cProfile's own overhead inflates
Python-heavy groups (roughly 1.5-2x here), so read the groups as shares; the unprofiled µs per joint step is
printed too.

Targets: issue 2, wrapped >= 0.8x raw at n_envs=8 on Hopper 3x1 and Humanoid 9|8; issue 3 (the vectorised
observation builder, then the fast single-agent step and the lean per-copy pass), >= 1.5x raw on Hopper 3x1,
Ant 4x2 and Humanoid 9|8.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import numpy as np

from sb3_ma3po import THESIS_ENV_IDS, make_ma_vec_env
from sb3_ma3po.envs import make_parallel_env, parse_mamujoco_id
from sb3_ma3po.experiments.cli import known_env_id, positive_int

_clock = time.perf_counter  # --clock cpu: time.process_time


def stock_env(env_id: str):
    """The env as its own package ships it."""
    if env_id.startswith("MaMuJoCo-"):
        from gymnasium_robotics import mamujoco_v1

        return mamujoco_v1.parallel_env(*parse_mamujoco_id(env_id))
    return make_parallel_env(env_id)


def _stock_copies(env_id: str, n_copies: int, seed: int) -> list:
    """``n_copies`` stock envs, copy ``c`` reset with ``seed + c`` (as ``make_ma_vec_env`` seeds its copies)."""
    envs = [stock_env(env_id) for _ in range(n_copies)]
    for c, env in enumerate(envs):
        env.reset(seed=seed + c)
        for agent in env.possible_agents:
            env.action_space(agent).seed(seed + c)
    return envs


@dataclass
class Runner:
    """One variant, built, reset and with its actions pre-sampled: ``step(i)`` does item ``i``, one joint step of
    each of its ``n_envs`` copies; :meth:`run` times items ``start .. stop - 1`` on the module's clock."""

    step: Callable[[int], object]
    n_items: int
    n_envs: int
    close: Callable[[], object]

    def run(self, start: int, stop: int) -> float:
        step = self.step
        begin = _clock()
        for i in range(start, stop):
            step(i)
        return _clock() - begin


def _close_all(envs: list) -> None:
    for env in envs:
        env.close()


def raw_runner(env_id: str, n_envs: int, n_steps: int, seed: int) -> Runner:
    """The stock parallel env, ``n_envs`` copies stepped one after the other (a copy resets when it ends)."""
    envs = _stock_copies(env_id, n_envs, seed)
    rounds = [
        [{a: env.action_space(a).sample() for a in env.possible_agents} for env in envs] for _ in range(n_steps // n_envs)
    ]

    def step(i: int) -> None:
        for env, action in zip(envs, rounds[i]):
            env.step(action)
            if not env.agents:
                env.reset()

    return Runner(step, len(rounds), n_envs, lambda: _close_all(envs))


def single_agent_runner(env_id: str, n_envs: int, n_steps: int, seed: int, fast: bool = False) -> Runner:
    """The single-agent gymnasium env under the stock MaMuJoCo env, ``n_envs`` copies stepped alone (each resets
    when it ends); with ``fast``, through our exact fast step of it (:mod:`sb3_ma3po.envs.mamujoco_single_agent`)."""
    from sb3_ma3po.envs.mamujoco_single_agent import fast_single_agent_step

    envs = _stock_copies(env_id, n_envs, seed)
    singles = [env.single_agent_env for env in envs]
    steps = [(fast_single_agent_step(single)[0] if fast else None) or single.step for single in singles]
    rounds = [
        [
            env.map_local_actions_to_global_action({a: env.action_space(a).sample() for a in env.possible_agents})
            for env in envs
        ]
        for _ in range(n_steps // n_envs)
    ]

    def step(i: int) -> None:
        for single, single_step, action in zip(singles, steps, rounds[i]):
            _, _, terminated, truncated, _ = single_step(action)
            if terminated or truncated:
                single.reset()

    return Runner(step, len(rounds), n_envs, lambda: _close_all(envs))


def presampled_actions(vec_env, n_envs: int, n_steps: int, seed: int) -> np.ndarray:
    vec_env.action_space.seed(seed)
    n_vec_steps = max(1, n_steps // n_envs)
    return np.stack([np.stack([vec_env.action_space.sample() for _ in range(vec_env.num_envs)]) for _ in range(n_vec_steps)])


def vec_runner(vec_env, n_envs: int, n_steps: int, seed: int) -> Runner:
    """A row-per-agent VecEnv of ``n_envs`` copies (it auto-resets), pre-sampled actions."""
    vec_env.reset()
    actions = presampled_actions(vec_env, n_envs, n_steps, seed)
    return Runner(lambda i: vec_env.step(actions[i]), len(actions), n_envs, vec_env.close)


def without(env_id: str, attribute: str) -> Callable:
    """A factory of our MaMuJoCo env with ``attribute`` set to ``None``: ``observation_builder`` (Gymnasium-Robotics'
    build_obs) or ``single_agent_step`` (gymnasium's own step)."""

    def make():
        env = make_parallel_env(env_id)
        setattr(env, attribute, None)
        return env

    return make


def wrapped_runner(
    env_id: str, n_envs: int, n_steps: int, seed: int, num_cpus: int, switched_off: str | None = None
) -> Runner:
    env = env_id if switched_off is None else without(env_id, switched_off)
    return vec_runner(make_ma_vec_env(env, n_envs=n_envs, seed=seed, num_cpus=num_cpus), n_envs, n_steps, seed)


def supersuit_runner(env_id: str, n_envs: int, n_steps: int, seed: int) -> Runner:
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
    return vec_runner(vec_env, n_envs, n_steps, seed)


def interleaved_round(makers: dict[str, Callable[[int], Runner]], seed: int, chunk: int, reverse: bool) -> dict[str, float]:
    """One round: build every variant, then step them in turns of about ``chunk`` joint steps each until all are
    done (so a change of the machine's load hits every variant alike); joint steps per second of each."""
    runners = {name: make(seed) for name, make in makers.items()}
    order = list(runners)[::-1] if reverse else list(runners)
    elapsed = dict.fromkeys(order, 0.0)
    done = dict.fromkeys(order, 0)
    while any(done[name] < runners[name].n_items for name in order):
        for name in order:
            runner = runners[name]
            stop = min(done[name] + max(1, chunk // runner.n_envs), runner.n_items)
            if done[name] < stop:
                elapsed[name] += runner.run(done[name], stop)
                done[name] = stop
    for runner in runners.values():
        runner.close()
    return {name: runners[name].n_items * runners[name].n_envs / elapsed[name] for name in order}


# --- profile ----------------------------------------------------------------------------------------
_GROUPS = (  # (group, substring of the profiled function's file or name), first match wins
    ("mujoco mj_step", "mj_step"),
    ("mujoco other", "mujoco._"),
    ("single-agent env (gymnasium/envs/mujoco)", "gymnasium/envs/mujoco/"),
    ("our fast single-agent step (sb3_ma3po/envs/mamujoco_single_agent.py)", "sb3_ma3po/envs/mamujoco_single_agent"),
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
    # (file, line, name) -> (primitive calls, calls, tottime, cumtime, callers)
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]  # undocumented: typeshed's Stats omits it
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
    parser.add_argument("--envs", nargs="+", type=known_env_id, default=list(THESIS_ENV_IDS))
    parser.add_argument("--n-envs", nargs="+", type=positive_int, default=[8])
    parser.add_argument("--num-cpus", type=int, default=0, help="subprocesses for the wrapped env (0 = in process)")
    parser.add_argument("--steps", type=positive_int, default=4000, help="joint steps per variant per round")
    parser.add_argument(
        "--chunk", type=positive_int, default=400, help="joint steps a variant runs before the next one takes its turn"
    )
    parser.add_argument("--rounds", type=positive_int, default=3)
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
    parser.add_argument(
        "--no-gymnasium-step", action="store_true", help="skip the column of ours with gymnasium's single-agent step"
    )
    parser.add_argument("--no-ceiling", action="store_true", help="skip the single-agent env columns")
    parser.add_argument(
        "--raw-copies", type=int, default=None, help="stock env copies of the raw loop (default: n_envs; 1: one env)"
    )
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

    columns = [  # (variant, steps/s header, ratio header); variants that did not run print "-"
        ("supersuit", "SuperSuit", "SuperSuit / raw"),
        ("build_obs", "ours with build_obs", "build_obs / raw"),
        ("gymnasium_step", "ours with gymnasium's step", "gymnasium step / raw"),
        ("ours", "make_ma_vec_env", f"**make_ma_vec_env / raw** (median of {args.rounds})"),
        ("single", "single-agent env", "ceiling / raw"),
        ("fast_single", "fast single-agent step", "fast ceiling / raw"),
    ]
    header = ["env", "n_envs", "num_cpus", "raw steps/s", *(f"{c[1]} steps/s" for c in columns), *(c[2] for c in columns)]
    print("| " + " | ".join(header) + " |")
    print("|" + "---|" * len(header))
    for env_id in args.envs:
        mamujoco = env_id.startswith("MaMuJoCo-")
        for n_envs in args.n_envs:
            raw_copies = n_envs if args.raw_copies is None else args.raw_copies
            steps, cpus = args.steps, args.num_cpus
            # each variant: seed -> its Runner
            variants: dict[str, Callable[[int], Runner]] = {
                "raw": partial(raw_runner, env_id, raw_copies, steps),
                "ours": partial(wrapped_runner, env_id, n_envs, steps, num_cpus=cpus),
            }
            if not args.no_supersuit:
                variants["supersuit"] = partial(supersuit_runner, env_id, n_envs, steps)
            if mamujoco and not args.no_build_obs:
                variants["build_obs"] = partial(
                    wrapped_runner, env_id, n_envs, steps, num_cpus=cpus, switched_off="observation_builder"
                )
            if mamujoco and not args.no_gymnasium_step:
                variants["gymnasium_step"] = partial(
                    wrapped_runner, env_id, n_envs, steps, num_cpus=cpus, switched_off="single_agent_step"
                )
            if mamujoco and not args.no_ceiling:
                variants["single"] = partial(single_agent_runner, env_id, n_envs, steps)
                variants["fast_single"] = partial(single_agent_runner, env_id, n_envs, steps, fast=True)
            results: dict[str, list[float]] = {name: [] for name in variants}
            for round_ in range(args.rounds):
                for name, steps_per_second in interleaved_round(
                    variants, args.seed + round_, args.chunk, round_ % 2 == 1
                ).items():
                    results[name].append(steps_per_second)
            cells = [_cell(results, name) for name, _, _ in columns]
            row = [env_id, str(n_envs), str(args.num_cpus), f"{np.median(results['raw']):.0f}", *(c[0] for c in cells)]
            row += [f"**{ratio}**" if name == "ours" else ratio for (name, _, _), (_, ratio) in zip(columns, cells)]
            print("| " + " | ".join(row) + " |", flush=True)
    raw_note = "" if args.raw_copies is None else f"; raw: {args.raw_copies} cop{'y' if args.raw_copies == 1 else 'ies'}"
    print(
        f"\n`python {' '.join(sys.argv)}` ({args.clock} clock, {args.steps} joint steps per variant per round in turns of "
        f"{args.chunk}{raw_note})"
    )


if __name__ == "__main__":
    main()
