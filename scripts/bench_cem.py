"""COVDN's and COMIX's cross-entropy method (CEM): the batched CEM against the computation it replaced, in one invocation.

Every gradient step of COVDN / COMIX finds the target's greedy actions by CEM (64 candidates, 6 elites, 2 iterations:
the target Q-network on 64 x 2 candidates for every agent of every sample of the batch), and acting does the same for
the rollout's observations. ``new`` is :meth:`CEMQPolicy.greedy_scaled_actions
<sb3_ma3po.covdn.policies.CEMQPolicy.greedy_scaled_actions>` (the observation's part of the first layer once per
(sample, agent), the candidates through the network in cache-sized blocks of one agent's, every layer of a block
before the next block, in reused buffers, the hidden layers through oneDNN's fused linear); ``old`` is
the computation it replaced, kept as ``CEMQPolicy._greedy_scaled_actions_reference`` (the whole Q-network on the
observation concatenated to every candidate). Both run on the same model, swapped in for each timing.

FACMAC's settings: batch 100, two hidden layers of 64, 64 / 6 / 2; ``--n-envs`` copies act (FACMAC: 1). Figures are
ms of this process' CPU time (``time.process_time``) per gradient step (``model.train``, everything included: replay
sampling, the target's CEM, the loss, backward, Adam, Polyak), the minor page faults of a gradient step, ms per CEM
of a batch's next observations on the target network (the CEM part of a step alone) and per acting call (the
greedy actions of the copies' observations). Each round times both, in an order that alternates between rounds; a
ratio is the median of the per-round ratios, so machine noise hits both alike.

The old computation's cost swings with the page faults: its large temporaries are allocated afresh every iteration
and, when the allocator has handed their memory back to the system, faulted in again page by page (the column
shows how many); the new one reuses its buffers. Without faults the floor of both is the 64 x 64 hidden layer on
64 x 2 candidates of every agent of every sample (157M multiply-adds a step for 3 agents), which the new one cannot
avoid either.

    python scripts/bench_cem.py                          # Hopper 3x1 and predator-prey, COVDN and COMIX
    python scripts/bench_cem.py --rounds 11 --steps 20
    python scripts/bench_cem.py --threads 2              # torch's intra-op threads (default 1, as bench_algos)
    python scripts/bench_cem.py --baseline-rev 60a643d --batch-sizes 100 800 --rounds 5   # against another commit
    python scripts/bench_cem.py --kernels --steps 2000 --rounds 5   # one CEM layer: addmm (MKL) against oneDNN

``--baseline-rev REV`` times the gradient step of the package as it was at commit ``REV`` (``git archive`` into a
temporary folder) against this checkout's, each in a fresh subprocess per round (``PYTHONPATH`` pointing at its
tree, rounds alternating which goes first), with the same model settings through the public API. ``60a643d`` is the
code the throughput issue was filed against; its COVDN / COMIX ran the CEM through the whole Q-network on every
candidate, like ``old`` above, plus the per-call draws that were later fixed and saved. The zoo's predator-prey files
train on batches of 800 (FACMAC's 32 episodes), its MaMuJoCo files on 100.

One torch thread by default: on a machine shared with other work a second thread mostly waits for a core (and its
spinning counts as CPU time), so multi-threaded figures say more about the load than about the code.

Target (throughput issue, part 4): gradient steps >= 3x faster, greedy actions unchanged within float rounding
(``tests/test_baselines.py``).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import resource
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

import numpy as np
import torch as th

# Only what every revision's package has: the --worker subprocess of --baseline-rev runs this file against an older
# package (60a643d has no sb3_ma3po.experiments.cli; main imports it, the worker does not)
from sb3_ma3po import COMIX, COVDN, make_ma_vec_env

ALGOS = {"covdn": COVDN, "comix": COMIX}


def build(algo: str, env_id: str, args: argparse.Namespace):
    """A model with FACMAC's settings and a buffer of ``--learning-starts`` random joint transitions.

    :param algo: ``"covdn"`` or ``"comix"``
    :param env_id: a registered env id
    :param args: the command line
    :return: the model and a tensor of the copies' observations ``(n_envs, n_agents, obs_dim)``
    """
    env = make_ma_vec_env(env_id, n_envs=args.n_envs, seed=args.seed)
    model = ALGOS[algo](
        "MlpPolicy", env, learning_starts=args.learning_starts, batch_size=args.batch_size, buffer_size=100_000,
        seed=args.seed, device="cpu", policy_kwargs=dict(net_arch=[64, 64], cem_samples=64, cem_elites=6, cem_iterations=2),
    )  # fmt: skip
    model.learn(args.learning_starts)  # random actions: fills the buffer, no training yet
    obs = th.as_tensor(env.reset(), dtype=th.float32).reshape(args.n_envs, env.n_agents, -1)
    return model, obs


def timed(function: Callable[[], object], repeats: int) -> tuple[float, float]:
    """ms of CPU time and page faults per call of ``function``, over ``repeats`` calls.

    :param function: what to time
    :param repeats: calls
    :return: ms per call, minor page faults per call
    """
    faults = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    start = time.process_time()
    for _ in range(repeats):
        function()
    elapsed = time.process_time() - start
    return elapsed / repeats * 1e3, (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - faults) / repeats


def run(algo: str, env_id: str, args: argparse.Namespace) -> dict[str, dict[str, list[float]]]:
    """Interleaved rounds of old and new: ms per gradient step, its page faults, ms per CEM of a batch's next
    observations (the target's, as in the step) and per acting call.

    :param algo: ``"covdn"`` or ``"comix"``
    :param env_id: a registered env id
    :param args: the command line
    :return: ``{"step" | "faults" | "cem" | "act": {"old" | "new": [per round]}}``
    """
    model, obs = build(algo, env_id, args)
    policy = model.policy
    next_obs = model.replay_buffer.sample(args.batch_size).next_observations
    greedy = {"new": policy.greedy_scaled_actions, "old": policy._greedy_scaled_actions_reference}
    results: dict[str, dict[str, list[float]]] = {key: {"old": [], "new": []} for key in ("step", "faults", "cem", "act")}
    for variant in greedy.values():  # warm up both
        policy.greedy_scaled_actions = variant
        model.train(gradient_steps=2, batch_size=args.batch_size)
        variant(obs)
    for round_ in range(args.rounds):
        for name in ("old", "new") if round_ % 2 == 0 else ("new", "old"):
            policy.greedy_scaled_actions = variant = greedy[name]
            ms, faults = timed(lambda: model.train(gradient_steps=1, batch_size=args.batch_size), args.steps)
            results["step"][name].append(ms)
            results["faults"][name].append(faults)
            results["cem"][name].append(timed(partial(variant, next_obs, target=True), args.steps)[0])
            results["act"][name].append(timed(partial(variant, obs), args.acts)[0])
    return results


def step_times(algo: str, env_id: str, args: argparse.Namespace) -> list[float]:
    """In a ``--worker`` subprocess: ms of CPU time per gradient step, per repeat, of the package on ``sys.path``.

    Only the public API both revisions share: the model :func:`build` makes, ``train`` timed over ``--steps``
    gradient steps of ``--batch-size``, ``--repeats`` times after two of warm-up.

    :return: ms per gradient step, one value per repeat
    """
    th.set_num_threads(args.threads)
    model, _ = build(algo, env_id, args)
    model.train(gradient_steps=2, batch_size=args.batch_size)
    return [
        timed(lambda: model.train(gradient_steps=1, batch_size=args.batch_size), args.steps)[0] for _ in range(args.repeats)
    ]


def worker_main() -> None:
    """``--worker ALGO ENV ...``, as :func:`worker_times` calls it: prints the package it imported and
    :func:`step_times`, one JSON line. Parses with plain types, so that it runs against any revision's package."""
    parser = argparse.ArgumentParser()
    parser.add_argument("--worker", nargs=2, required=True)
    for flag in ("--batch-size", "--threads", "--steps", "--repeats", "--n-envs", "--learning-starts", "--seed"):
        parser.add_argument(flag, type=int, required=True)
    args = parser.parse_args()
    algo, env_id = args.worker
    ms = step_times(algo, env_id, args)
    import sb3_ma3po

    print(json.dumps({"package": str(Path(sb3_ma3po.__file__).parent), "ms": ms}))


def export_tree(rev: str) -> Path:
    """This repository's files at commit ``rev`` in a new temporary folder (``git archive``; nothing is checked out).

    :param rev: any git revision
    :return: the folder (the caller removes it)
    """
    repo = Path(__file__).resolve().parent.parent
    archive = subprocess.run(["git", "-C", str(repo), "archive", "--format=tar", rev], capture_output=True, check=False)
    if archive.returncode:
        raise SystemExit(f"--baseline-rev {rev!r}: git archive failed: {archive.stderr.decode().strip()}")
    folder = Path(tempfile.mkdtemp(prefix=f"bench-cem-{rev}-"))
    with tarfile.open(fileobj=io.BytesIO(archive.stdout)) as tar:
        tar.extractall(folder, filter="data")
    return folder


def worker_times(tree: Path, algo: str, env_id: str, batch_size: int, args: argparse.Namespace) -> list[float]:
    """:func:`step_times` of the package in ``tree``, in a fresh subprocess; checks which package it imported."""
    command = [sys.executable, __file__, "--worker", algo, env_id, "--batch-size", str(batch_size), "--threads",
               str(args.threads), "--steps", str(args.steps), "--repeats", str(args.repeats), "--n-envs", str(args.n_envs),
               "--learning-starts", str(args.learning_starts), "--seed", str(args.seed)]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=False)
    if done.returncode:
        raise SystemExit(f"worker for {tree} failed:\n{done.stderr[-3000:]}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if Path(result["package"]).resolve() != (tree / "sb3_ma3po").resolve():
        raise SystemExit(f"the worker for {tree} imported sb3_ma3po from {result['package']}")
    return result["ms"]


def against_revision(args: argparse.Namespace) -> None:
    """``--baseline-rev``: the table of gradient steps, that commit's package against this checkout's."""
    current = Path(__file__).resolve().parent.parent
    baseline = export_tree(args.baseline_rev)
    try:
        print(
            f"gradient step of {args.baseline_rev} against this checkout: n_envs={args.n_envs} net_arch=[64, 64] "
            f"CEM 64/6/2 rounds={args.rounds} repeats={args.repeats} x steps={args.steps} threads={args.threads}; "
            "ms of CPU time, medians over rounds\n"
        )
        print(f"| env | algorithm | batch | {args.baseline_rev} ms | this checkout ms | ratio |")
        print("|---|---|---|---|---|---|")
        for env_id in args.envs:
            for algo in args.algos:
                for batch_size in args.batch_sizes:
                    runs: dict[str, list[float]] = {"old": [], "new": []}
                    for round_ in range(args.rounds):
                        order = (("old", baseline), ("new", current))
                        for name, tree in order if round_ % 2 == 0 else order[::-1]:
                            runs[name].append(float(np.median(worker_times(tree, algo, env_id, batch_size, args))))
                    print("| " + " | ".join([env_id, algo, str(batch_size), *cells(runs)]) + " |", flush=True)
    finally:
        shutil.rmtree(baseline, ignore_errors=True)


def _addmm_relu(bias: th.Tensor, x: th.Tensor, weight: th.Tensor, out: th.Tensor) -> th.Tensor:
    """A CEM block's hidden layer as the ``addmm`` path runs it: the product into a buffer, the ReLU in place."""
    return th.addmm(bias, x, weight, out=out).relu_()


def kernels(args: argparse.Namespace) -> None:
    """``--kernels``: one 64 x 64 hidden layer with its ReLU, as the CEM's blocks run it, through ``addmm`` (MKL)
    and through oneDNN's fused linear, at an acting call's, the threshold's and a gradient step's block sizes: us
    per call (best of the rounds) and GFLOPS, one torch thread."""
    from sb3_ma3po.covdn import policies

    th.set_num_threads(args.threads)
    print(f"one 64 x 64 layer + ReLU, threads={args.threads}, best of {args.rounds} rounds of {args.steps} calls\n")
    print("| rows | addmm us | addmm GFLOPS | oneDNN us | oneDNN GFLOPS | oneDNN / addmm time |")
    print("|---|---|---|---|---|---|")
    generator = th.Generator().manual_seed(args.seed)
    for rows in (192, policies.ONEDNN_MIN_ROWS, 4096):
        x, weight, bias = (th.randn(shape, generator=generator) for shape in ((rows, 64), (64, 64), (64,)))
        out, weight_in_out = th.empty(rows, 64), weight.t().contiguous()
        calls: dict[str, Callable[[], object]] = {"addmm": partial(_addmm_relu, bias, x, weight_in_out, out)}
        if policies.ONEDNN_LINEAR:
            calls["oneDNN"] = partial(th.ops.mkldnn._linear_pointwise, x, weight, bias, "relu", [], "")
        best = {}
        for name, call in calls.items():
            timed(call, args.steps)  # warm-up
            best[name] = min(timed(call, args.steps)[0] for _ in range(args.rounds)) * 1e3  # us
        flops = 2 * rows * 64 * 64
        row = [str(rows), f"{best['addmm']:.1f}", f"{flops / best['addmm'] / 1e3:.0f}"]
        if "oneDNN" in best:
            row += [f"{best['oneDNN']:.1f}", f"{flops / best['oneDNN'] / 1e3:.0f}", f"{best['oneDNN'] / best['addmm']:.2f}"]
        else:
            row += ["-", "-", "- (no oneDNN linear in this PyTorch)"]
        print("| " + " | ".join(row) + " |", flush=True)


def cells(runs: dict[str, list[float]]) -> list[str]:
    """Table cells: the median old and new ms, and the median of the per-round ratios old / new.

    :param runs: ``{"old" | "new": [ms per round]}``
    :return: three cells
    """
    old, new = np.array(runs["old"]), np.array(runs["new"])
    return [f"{np.median(old):.2f}", f"{np.median(new):.2f}", f"{np.median(old / new):.2f}x"]


def main() -> None:
    if sys.argv[1:2] == ["--worker"]:  # a --baseline-rev worker: the arguments its parent wrote, the old package
        worker_main()
        return
    from sb3_ma3po.experiments.cli import known_env_id, positive_int

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="+", type=known_env_id, default=["MaMuJoCo-Hopper-3x1", "PredatorPrey-3a"])
    parser.add_argument("--algos", nargs="+", default=list(ALGOS), choices=list(ALGOS))
    parser.add_argument(
        "--batch-size", type=positive_int, default=100, help="joint transitions per gradient step (FACMAC: 100)"
    )
    parser.add_argument("--n-envs", type=positive_int, default=1, help="env copies acting (FACMAC: 1)")
    parser.add_argument("--learning-starts", type=int, default=1000, help="random joint transitions in the buffer")
    parser.add_argument("--rounds", type=positive_int, default=11)
    parser.add_argument("--steps", type=positive_int, default=10, help="gradient steps per round and variant")
    parser.add_argument("--acts", type=positive_int, default=50, help="acting calls per round and variant")
    parser.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--baseline-rev", help="time the gradient step against the package at this git commit")
    parser.add_argument("--batch-sizes", type=positive_int, nargs="+", default=[100], help="with --baseline-rev")
    parser.add_argument("--repeats", type=positive_int, default=3, help="with --baseline-rev: timings per subprocess")
    parser.add_argument("--kernels", action="store_true", help="time one CEM layer through addmm and oneDNN, and exit")
    args = parser.parse_args()
    if args.kernels:
        kernels(args)
        return
    if args.baseline_rev:
        against_revision(args)
        return
    th.set_num_threads(args.threads)

    print(
        f"batch_size={args.batch_size} n_envs={args.n_envs} net_arch=[64, 64] CEM 64/6/2 rounds={args.rounds} "
        f"steps={args.steps} acts={args.acts} threads={args.threads}; ms of CPU time, medians over rounds\n"
    )
    print(
        "| env | algorithm | gradient step old ms | new ms | ratio | page faults/step old | new "
        "| target CEM old ms | new ms | ratio | acting call old ms | new ms | ratio |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for env_id in args.envs:
        for algo in args.algos:
            results = run(algo, env_id, args)
            faults = [f"{np.median(results['faults'][name]):.0f}" for name in ("old", "new")]
            row = [env_id, algo, *cells(results["step"]), *faults, *cells(results["cem"]), *cells(results["act"])]
            print("| " + " | ".join(row) + " |", flush=True)


if __name__ == "__main__":
    main()
