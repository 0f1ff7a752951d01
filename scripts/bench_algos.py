"""End-to-end training throughput of the package's algorithms against single-agent SB3 PPO, in one invocation.

Every algorithm trains on the same ``make_ma_vec_env`` env with the same ``n_envs``, ``n_steps``, ``n_epochs``
and networks (one hidden layer of 64 ReLU units, the thesis' size); the baseline row, ``sb3-ppo``, is SB3's own
PPO on the single-agent Gymnasium robot the MaMuJoCo task splits up (``Hopper-v5`` for
``MaMuJoCo-Hopper-3x1``), with the same settings and ``batch_size`` samples per minibatch. Figures are joint env
steps per second (one step of one env copy, all agents; for ``sb3-ppo`` one env step), end to end, split into
rollout and training time. Each round trains every algorithm once, one after the other, the order rotated by one
algorithm each round (so that none always runs first, or right after the same one); ratios are medians of per-round
ratios (noise on this shared machine hits all alike), and ``best`` is the best round's. The two interval columns give
a distribution-free 95% interval of the median per-round ratio against ``sb3-ppo`` and against MAPPO (order
statistics of the rounds: it needs at least 6 rounds, and with 9 it is the 2nd to the 8th of them): a target
inside the interval is not settled by the invocation.

``batch_size`` means joint transitions for MA3PO/MAPPO (a minibatch of 256 holds 256 * n_agents agent samples);
IPPO (``ppo``, SB3's PPO on the agent rows) gets ``batch_size * n_agents`` rows, so every algorithm makes the
same number of gradient steps on the same agent samples.

    python scripts/bench_algos.py                                  # Hopper 3x1, the issue's settings
    python scripts/bench_algos.py --envs MaMuJoCo-Hopper-3x1 PredatorPrey-3a --rounds 3
    python scripts/bench_algos.py --algos covdn comix maddpg facmaddpg --iterations 1

The off-policy baselines run one gradient step of 100 joint transitions per env step of every copy (FACMAC's
MaMuJoCo rate per copy) with two hidden layers of 64.

Each timed run starts after ``--warmup`` untimed iterations (default 1) of the same model: what is measured is the
steady state a long run spends its time in, not one-time costs (MA3PO's first ``torch.func`` transform alone takes
~0.3-0.5 s, a tenth of a three-iteration run and nothing of a 1M-step one). ``--warmup 0`` times from a fresh model.

``--clock cpu`` times this process' CPU time instead of the wall clock (everything runs in this process on one
torch thread, so that is the work itself): steadier on a machine whose other cores are busy.

    python scripts/bench_algos.py --algos ma3po mappo ppo --rounds 5 --clock cpu

``ma3po:<estimator>`` is MA3PO with that meta-gradient estimator (``linear``, ``preconditioned``, the default,
or ``unrolled`` with its default ``meta_unroll_steps``); ``iteration vs MAPPO`` is the time of one iteration
(a rollout and a training phase of the same joint steps) over MAPPO's, the inverse of the throughput ratio:

    python scripts/bench_algos.py --algos mappo ma3po:linear ma3po:preconditioned ma3po:unrolled --clock cpu

Targets (throughput issue): MA3PO >= 1.0x and MAPPO >= 1.15x ``sb3-ppo``; MA3PO >= 0.9x MAPPO. Intrinsic-reward
issue: MA3PO's iteration <= 1.3x MAPPO's.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.env_util import make_vec_env
from torch import nn

from sb3_ma3po import MAPPO, make_ma_vec_env
from sb3_ma3po.algorithms import ALGORITHMS
from sb3_ma3po.common.off_policy.base import MultiAgentOffPolicyAlgorithm
from sb3_ma3po.envs import parse_mamujoco_id
from sb3_ma3po.experiments.cli import known_env_id, positive_int
from sb3_ma3po.ma3po.meta_gradient import META_GRADIENTS

BASELINE = "sb3-ppo"
ESTIMATORS = [f"ma3po:{name}" for name in META_GRADIENTS]  # MA3PO with one meta-gradient estimator


CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}
now = time.perf_counter


def timed(model: Any) -> dict[str, float]:
    """Wrap the model's ``collect_rollouts`` and ``train`` to add up their time (``--clock``)."""
    clock = {"rollout": 0.0, "train": 0.0}

    def wrap(name: str, key: str) -> None:
        method: Callable = getattr(model, name)

        def timed_method(*args: Any, **kwargs: Any) -> Any:
            start = now()
            try:
                return method(*args, **kwargs)
            finally:
                clock[key] += now() - start

        setattr(model, name, timed_method)

    wrap("collect_rollouts", "rollout")
    wrap("train", "train")
    return clock


def median_interval(values: Sequence[float], level: float = 0.95) -> tuple[float, float] | None:
    """A distribution-free interval of the median: the ``k``-th smallest and largest of ``values``, ``k`` the largest
    whose coverage ``1 - 2 P(Binomial(n, 1/2) < k)`` is at least ``level`` (``None`` when even the range falls short,
    fewer than 6 values at 95%)."""
    n = len(values)
    ordered = sorted(values)
    interval = None
    for k in range(1, n // 2 + 1):
        tail = sum(math.comb(n, i) for i in range(k)) / 2**n  # P(Binomial(n, 1/2) <= k - 1)
        if 1 - 2 * tail < level:
            break
        interval = (ordered[k - 1], ordered[n - k])
    return interval


def single_agent_id(env_id: str) -> str | None:
    """The Gymnasium robot a MaMuJoCo id splits up (``None`` for other envs)."""
    try:
        scenario, _ = parse_mamujoco_id(env_id)
    except ValueError:
        return None
    candidate = f"{scenario}-v5"
    return candidate if candidate in gymnasium.registry else None


def build(algo: str, env_id: str, args: argparse.Namespace, seed: int) -> tuple[BaseAlgorithm, int, int]:
    """The model, the ``learn`` budget in its own units, and the joint env steps that budget is."""
    joint_steps = args.iterations * args.n_steps * args.n_envs
    common = dict(n_steps=args.n_steps, n_epochs=args.n_epochs, seed=seed, device="cpu", verbose=0)
    small = dict(net_arch=dict(pi=[64], vf=[64]), activation_fn=nn.ReLU)
    if algo == BASELINE:
        robot = single_agent_id(env_id)
        if robot is None:
            raise SystemExit(f"{BASELINE} needs a MaMuJoCo env (it trains the single-agent robot); {env_id!r} is not one")
        env = make_vec_env(robot, n_envs=args.n_envs, seed=seed)
        return PPO("MlpPolicy", env, batch_size=args.batch_size, policy_kwargs=small, **common), joint_steps, joint_steps
    algo, _, estimator = algo.partition(":")
    entry = ALGORITHMS[algo]
    cls = entry.cls  # the registry's type[BaseAlgorithm]: narrowed below to the class whose arguments are passed
    env = make_ma_vec_env(env_id, n_envs=args.n_envs, seed=seed)
    model: BaseAlgorithm
    if entry.off_policy:
        assert issubclass(cls, MultiAgentOffPolicyAlgorithm), cls
        model = cls(
            "MlpPolicy", env, learning_starts=0, batch_size=100, buffer_size=100_000, train_freq=1, gradient_steps=1,
            policy_kwargs=dict(net_arch=[64, 64]), seed=seed, device="cpu", **entry.overrides,
        )  # fmt: skip
        return model, joint_steps, joint_steps
    if algo == "ppo":  # IPPO: SB3's PPO on the agent rows, budgets in joint steps
        assert issubclass(cls, PPO), cls
        return (
            cls("MlpPolicy", env, batch_size=args.batch_size * env.n_agents, policy_kwargs=small, **common),
            joint_steps,
            joint_steps,
        )
    assert issubclass(cls, MAPPO), cls  # MA3PO's and MAPPO's entries
    overrides = {**entry.overrides, **({"meta_gradient": estimator} if estimator else {})}
    model = cls("MlpPolicy", env, batch_size=args.batch_size, policy_kwargs=dict(net_arch=[64]), **common, **overrides)
    return model, joint_steps, joint_steps


def run(algo: str, env_id: str, args: argparse.Namespace, seed: int) -> dict[str, float]:
    model, budget, joint_steps = build(algo, env_id, args, seed)
    if args.warmup:  # untimed: one-time costs (first torch.func transform, allocator) a long run pays once
        model.learn(args.warmup * args.n_steps * args.n_envs)
    clock = timed(model)
    start = now()
    model.learn(budget, reset_num_timesteps=not args.warmup)
    elapsed = now() - start
    assert model.env is not None  # learn ran on it
    model.env.close()
    return {"total": joint_steps / elapsed, "rollout": clock["rollout"], "train": clock["train"]}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", type=known_env_id, default=["MaMuJoCo-Hopper-3x1"])
    parser.add_argument("--algos", nargs="+", default=["ma3po", "mappo", "ppo"], choices=[*ALGORITHMS, BASELINE, *ESTIMATORS])
    parser.add_argument("--n-envs", type=positive_int, default=8)
    parser.add_argument("--n-steps", type=positive_int, default=512)
    parser.add_argument("--batch-size", type=positive_int, default=256, help="joint transitions (x n_agents rows for IPPO)")
    parser.add_argument("--n-epochs", type=positive_int, default=10)
    parser.add_argument("--iterations", type=positive_int, default=3, help="rollout + train iterations per timed run")
    parser.add_argument("--rounds", type=positive_int, default=3)
    parser.add_argument("--warmup", type=int, default=1, help="untimed iterations before the timed ones (0: none)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--clock", choices=list(CLOCKS), default="wall", help="wall or this process' CPU time")
    args = parser.parse_args(argv)
    th.set_num_threads(1)
    global now
    now = CLOCKS[args.clock]

    print(
        f"n_envs={args.n_envs} n_steps={args.n_steps} batch_size={args.batch_size} n_epochs={args.n_epochs} "
        f"iterations={args.iterations} (after {args.warmup} untimed) rounds={args.rounds}, one torch thread, "
        f"{args.clock} clock\n"
    )
    print(
        f"| env | algorithm | joint steps/s | rollout s | train s | vs {BASELINE} (best) | vs MAPPO | vs MA3PO "
        f"| iteration vs MAPPO | vs {BASELINE}, 95% interval | vs MAPPO, 95% interval |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for env_id in args.envs:
        algos = ([BASELINE] if single_agent_id(env_id) and BASELINE not in args.algos else []) + list(args.algos)
        results: dict[str, list[dict[str, float]]] = {algo: [] for algo in algos}
        for round_ in range(args.rounds):
            shift = round_ % len(algos)
            for algo in algos[shift:] + algos[:shift]:
                results[algo].append(run(algo, env_id, args, args.seed + round_))

        def per_round(algo: str, baseline: str, results: dict = results) -> list[float]:
            return [a["total"] / b["total"] for a, b in zip(results[algo], results[baseline])]

        def interval(algo: str, baseline: str, results: dict = results) -> str:
            if baseline not in results:
                return "-"
            bounds = median_interval(per_round(algo, baseline))
            return "-" if bounds is None else f"{bounds[0]:.2f}-{bounds[1]:.2f}"

        def ratio(algo: str, baseline: str, best: bool = False, results: dict = results, inverse: bool = False) -> str:
            if baseline not in results:
                return "-"
            ratios = per_round(algo, baseline)
            text = f"{np.median(np.reciprocal(ratios) if inverse else ratios):.2f}"
            if best:
                text += f" ({max(r['total'] for r in results[algo]) / max(r['total'] for r in results[baseline]):.2f})"
            return text

        for algo in algos:
            runs = results[algo]
            print(
                f"| {env_id} | {algo} | {np.median([r['total'] for r in runs]):.0f} "
                f"| {np.median([r['rollout'] for r in runs]):.1f} | {np.median([r['train'] for r in runs]):.1f} "
                f"| {ratio(algo, BASELINE, best=True)} | {ratio(algo, 'mappo')} | {ratio(algo, 'ma3po')} "
                f"| {ratio(algo, 'mappo', inverse=True)} | {interval(algo, BASELINE)} | {interval(algo, 'mappo')} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
