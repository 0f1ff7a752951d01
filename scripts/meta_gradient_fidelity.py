"""How faithful is each meta-gradient estimator? Cosine and norm ratio against the true meta-gradient.

The true meta-gradient ``∇_η J^PPO(θ_upd(η))`` differentiates through the *actual* policy phase: a float64
functional replay of every minibatch step (the same minibatches, losses, gradient clipping and Adam state,
``sb3_ma3po.ma3po.meta_gradient.replay_policy_phase``), checked to reproduce the phase's parameters. Each estimator
of ``MA3PO(meta_gradient=...)`` — ``linear`` (the thesis' one SGD step), ``preconditioned`` (the phase's Adam steps
linearised), ``unrolled`` (the last K steps replayed) — is compared with it in ``η``'s parameter space, on the
same recorded phase, for the default configuration (``zoo_hyperparams/ma3po.yml``) and the thesis' one
(``zoo_hyperparams/thesis/ma3po.yml``), over several seeds.

    python scripts/meta_gradient_fidelity.py --quick            # 3 seeds, short rollouts: under 5 minutes on 2 cores
    python scripts/meta_gradient_fidelity.py                    # 5 seeds, the YAMLs' rollouts, 2 measured iterations each

Prints one table row per (configuration, seed, iteration, estimator) and, per configuration and estimator, a line
``median cosine <x>`` (and the median norm ratio ``‖estimate‖ / ‖true‖``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import time
from typing import Any

import numpy as np
import torch as th

from sb3_ma3po.ma3po import MA3PO
from sb3_ma3po.ma3po.meta_gradient import PolicyPhaseRecord, cosine, norm_ratio

CONFIGS = {"default": "ma3po.yml", "thesis": "thesis/ma3po.yml"}
ESTIMATORS = ("linear", "preconditioned", "unrolled")


def build(config: str, env_id: str, seed: int, overrides: dict[str, Any]) -> MA3PO:
    """MA3PO with the zoo's hyperparameters of ``config`` for ``env_id`` (read as ``python -m sb3_ma3po.zoo`` does)."""
    import argparse as _argparse

    from sb3_ma3po.zoo import MultiAgentExperimentManager, hyperparams_folder, register

    register()
    manager = MultiAgentExperimentManager(
        _argparse.Namespace(env_kwargs=None), "ma3po", env_id, "/tmp/meta_gradient_fidelity", hyperparams=overrides,
        eval_freq=-1, seed=seed, verbose=0, config=str(hyperparams_folder() / CONFIGS[config]),
    )  # fmt: skip
    with contextlib.redirect_stdout(io.StringIO()):  # rl_zoo3 prints the hyperparameters whatever the verbosity
        raw, _ = manager.read_hyperparameters()
    hyperparams, manager.env_wrapper, _, manager.vec_env_wrapper = manager._preprocess_hyperparams(raw)
    env = manager.create_envs(manager.n_envs, no_log=True)
    model = MA3PO(env=env, seed=seed, device="cpu", verbose=0, **hyperparams)
    model.record_full_phase = True
    return model


def eta_gradient(model: MA3PO, record: PolicyPhaseRecord, sensitivity: th.Tensor) -> list[th.Tensor]:
    """``∇_η Σ g · r_in(η)`` for a sensitivity ``g = ∂J/∂r_in`` (the chain through ``η``, one backward pass)."""
    head = model.policy.intrinsic_reward
    intrinsic = head(record.observations, record.actions)
    return list(th.autograd.grad((sensitivity.detach() * intrinsic).sum(), list(head.parameters())))


def replay_error(model: MA3PO, record: PolicyPhaseRecord) -> float:
    """Max difference between the phase's parameters and a float64 replay of every step (no gradients)."""
    from sb3_ma3po.ma3po.meta_gradient import double_copy, functional_step, replay_policy_phase, to_double

    policy = double_copy(model.policy)
    step, params, state = record.snapshots[0]
    data = {k: v.double() if v.is_floating_point() else v for k, v in record.data.items()}
    fields = model.rollout_buffer.samples_class._fields
    schedule = model.clip_range
    assert callable(schedule)  # a schedule since _setup_model (SB3 declares the constructor's float | Schedule)
    clip_range = schedule(model._current_progress_remaining)

    def loss(indices: th.Tensor) -> th.Tensor:
        batch = model.rollout_buffer.samples_class(*(data[f][indices] for f in fields))
        return model._minibatch_loss(policy, batch, clip_range, None)[0]

    end = replay_policy_phase(
        policy, {n: v.double() for n, v in params.items()}, to_double(state), record.batch_indices[step:], loss,
        functional_step(model.policy.optimizer), lr=record.step_size, max_grad_norm=model.max_grad_norm,
    )  # fmt: skip
    actual = dict(model.policy.named_parameters())
    return max(float((end[n].detach() - actual[n].detach().double()).abs().max()) for n in end)


def measure(model: MA3PO, unroll_steps: int) -> dict[str, Any]:
    """Every estimator and the truth on the phase the model just recorded (before its meta step)."""
    record = model._pending_record
    assert record is not None and record.snapshots, "record_full_phase must be on"
    true_sensitivity = model.intrinsic_sensitivity(record, "unrolled", double=True)
    truth = eta_gradient(model, record, true_sensitivity)
    out: dict[str, Any] = {"replay_error": replay_error(model, record), "steps": record.n_steps}
    for estimator in ESTIMATORS:
        start = time.perf_counter()
        replay = {"steps": unroll_steps} if estimator == "unrolled" else {}
        estimate = eta_gradient(model, record, model.intrinsic_sensitivity(record, estimator, **replay))
        out[estimator] = {
            "cosine": cosine(estimate, truth),
            "norm_ratio": norm_ratio(estimate, truth),
            "seconds": time.perf_counter() - start,
        }
    return out


def run(config: str, env_id: str, seed: int, args: argparse.Namespace) -> list[dict[str, Any]]:
    overrides = {"n_steps": args.n_steps, "n_envs": args.n_envs} if args.n_steps else {}
    model = build(config, env_id, seed, overrides)
    results: list[dict[str, Any]] = []
    original = model._meta_step
    iteration = {"i": 0}

    def meta_step() -> None:  # measure on the recorded phase, then take the model's own meta step
        iteration["i"] += 1
        if model._pending_record is not None and iteration["i"] > args.warmup:
            results.append({"iteration": iteration["i"], **measure(model, args.unroll_steps)})
        original()

    model._meta_step = meta_step  # type: ignore[method-assign]
    rollout = model.n_steps * model.rollout_buffer.n_envs
    model.learn(rollout * (args.warmup + args.iterations))
    assert model.env is not None  # learn ran on it
    model.env.close()
    return results


def main(argv: list[str] | None = None) -> dict[str, dict[str, float]]:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="3 seeds, 256-step rollouts of 4 copies, 1 measured iteration")
    parser.add_argument("--env", default="MaMuJoCo-Hopper-3x1")
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=list(CONFIGS))
    parser.add_argument("--seeds", nargs="+", type=int, default=None)
    parser.add_argument("--warmup", type=int, default=2, help="iterations trained before measuring")
    parser.add_argument("--iterations", type=int, default=None, help="measured iterations per seed")
    parser.add_argument("--unroll-steps", type=int, default=16, help="K of the unrolled estimator")
    parser.add_argument("--n-steps", type=int, default=None, help="override the YAML's n_steps (with --n-envs)")
    parser.add_argument("--n-envs", type=int, default=None)
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds = args.seeds or [0, 1, 2]
        args.iterations = args.iterations or 1
        args.n_steps, args.n_envs = args.n_steps or 256, args.n_envs or 4
    args.seeds = args.seeds or [0, 1, 2, 3, 4]
    args.iterations = args.iterations or 2
    if args.n_steps and not args.n_envs:
        parser.error("--n-steps needs --n-envs")
    th.set_num_threads(1)

    print(f"{args.env}, warm-up {args.warmup} iterations, unrolled K = {args.unroll_steps}\n")
    print("| config | seed | iteration | phase steps | replay error | estimator | cosine | norm ratio | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    summary: dict[str, dict[str, float]] = {}
    for config in args.configs:
        rows = []
        for seed in args.seeds:
            for result in run(config, args.env, seed, args):
                rows.append(result)
                for estimator in ESTIMATORS:
                    r = result[estimator]
                    print(
                        f"| {config} | {seed} | {result['iteration']} | {result['steps']} | {result['replay_error']:.1e} "
                        f"| {estimator} | {r['cosine']:+.3f} | {r['norm_ratio']:.3g} | {r['seconds']:.2f} |",
                        flush=True,
                    )
        for estimator in ESTIMATORS:
            cosines = [row[estimator]["cosine"] for row in rows]
            ratios = [row[estimator]["norm_ratio"] for row in rows]
            summary[f"{config}/{estimator}"] = {
                "median_cosine": float(np.median(cosines)),
                "median_norm_ratio": float(np.median(ratios)),
            }
            spread = f"(min {min(cosines):.3f}, max {max(cosines):.3f})"
            ratio = f"median norm ratio {np.median(ratios):.3g}"
            print(f"{config} {estimator}: median cosine {np.median(cosines):.3f} {spread}, {ratio}")
    return summary


if __name__ == "__main__":
    main()
