"""``python -m sb3_ma3po.zoo train|enjoy [rl_zoo3 flags]``.

train   rl_zoo3's ``train`` (every flag of ``python -m rl_zoo3.train``) on multi-agent envs; defaults:
        ``--algo ma3po --env PredatorPrey-3a``, ``-conf zoo_hyperparams/<algo>.yml``,
        ``-tb <log folder>/tensorboard``,
        ``--num-threads 1`` on the CPU. SIGTERM stops it like Ctrl-C (the model, its VecNormalize
        statistics and the learning curve are saved; signals after the first are ignored until
        the saves are done), then it exits with 143.
enjoy   evaluate the team return of a trained model, optionally ``--record`` a video; takes rl_zoo3's
        ``enjoy`` flags (``python -m sb3_ma3po.zoo enjoy --help``).
"""

from __future__ import annotations

import importlib
import os
import signal
import sys

import rl_zoo3.train

from sb3_ma3po.zoo import (
    ALGORITHMS,
    MultiAgentExperimentManager,
    check_env_id,
    hyperparams_folder,
    interrupts,
    register,
    register_gym_id,
    yaml_entries,
)

DEFAULT_ALGO = "ma3po"
DEFAULT_ENV = "PredatorPrey-3a"


def _value(argv: list[str], *names: str) -> str | None:
    for i, arg in enumerate(argv):
        for name in names:
            if arg == name and i + 1 < len(argv):
                return argv[i + 1]
            if arg.startswith(name + "="):
                return arg.split("=", 1)[1]
    return None


def _values(argv: list[str], name: str) -> list[str]:
    """The values of a ``nargs="+"`` flag: the arguments after it up to the next flag (or its ``--flag=value``)."""
    for i, arg in enumerate(argv):
        if arg.startswith(name + "="):
            return [arg.split("=", 1)[1]]
        if arg == name:
            values = []
            for value in argv[i + 1 :]:
                if value.startswith("-"):
                    break
                values.append(value)
            return values
    return []


def _check_budget(argv: list[str]) -> None:
    """``-n`` below 1 fails naming the flag; -1 (rl_zoo3's default) means the YAML's budget."""
    value = _value(argv, "-n", "--n-timesteps")
    if value is None:
        return
    try:
        number = int(value)
    except ValueError:
        number = 0
    if number < 1 and number != -1:
        raise SystemExit(f"argument -n/--n-timesteps: must be >= 1 (or -1: the YAML's budget), got {value}")


def _check_eval_sizes(argv: list[str]) -> None:
    """``--n-eval-envs`` and ``--eval-episodes`` below 1 fail naming the flag (not the env's ``n_envs``, later)."""
    for flag in ("--n-eval-envs", "--eval-episodes"):
        value = _value(argv, flag)
        if value is not None and not (value.lstrip("-").isdigit() and int(value) >= 1):
            raise SystemExit(f"argument {flag}: must be an integer >= 1, got {value}")


def _check_yaml_entry(argv: list[str], env_id: str) -> None:
    """The hyperparameter file has an entry for the env: rl_zoo3 says only 'Hyperparameters not found for
    ma3po-<id>' after setting up the run."""
    conf = _value(argv, "-conf", "--conf-file")
    if conf is None or not conf.endswith((".yml", ".yaml")) or not os.path.isfile(conf):
        return  # rl_zoo3 reports a missing file or reads a Python module
    entries = list(yaml_entries(conf))
    if env_id not in entries:
        raise SystemExit(
            f"argument --env: {conf} has no entry {env_id!r}; its entries: {', '.join(map(str, entries))}. "
            "Pass -conf FILE with an entry for it (a copy of an entry of the same family is a start)."
        )


def train_argv(argv: list[str]) -> list[str]:
    """rl_zoo3 arguments with our defaults filled in."""
    argv = list(argv)
    algo = _value(argv, "--algo")
    if algo is None:
        algo = DEFAULT_ALGO
        argv += ["--algo", algo]
    if _value(argv, "--env") is None:
        argv += ["--env", DEFAULT_ENV]
    if _value(argv, "-conf", "--conf-file") is None:
        if algo not in ALGORITHMS:  # rl_zoo3 lists SB3's algorithms too; there are no YAMLs of them here
            raise SystemExit(
                f"argument --algo: {algo!r} has no zoo_hyperparams/{algo}.yml; this launcher's algorithms are "
                f"{', '.join(ALGORITHMS)} (pass -conf FILE for your own hyperparameters; SB3's own algorithms on "
                "single-agent envs: python -m rl_zoo3.train)"
            )
        argv += ["-conf", str(hyperparams_folder() / f"{algo}.yml")]
    if _value(argv, "-tb", "--tensorboard-log") is None:
        argv += ["-tb", f"{_value(argv, '-f', '--log-folder') or 'logs'}/tensorboard"]
    if _value(argv, "--num-threads") is None and (_value(argv, "--device") or "auto") in ("cpu", "auto"):
        # One torch thread: the networks are small, and with more threads several runs (or Optuna workers) on a
        # few cores thrash — measured 6x slower with two 2-thread workers on 2 cores.
        argv += ["--num-threads", "1"]
    return argv


def train(argv: list[str]) -> None:
    argv = train_argv(argv)
    env_id = _value(argv, "--env")
    assert env_id is not None
    _check_budget(argv)
    _check_eval_sizes(argv)
    for module in _values(argv, "--gym-packages"):  # before the id check: they may register_env the id
        importlib.import_module(module)
    try:
        check_env_id(env_id)
    except ValueError as error:  # an unknown id, or a MaMuJoCo scenario / partition that does not exist
        raise SystemExit(f"argument --env: {error}") from None
    _check_yaml_entry(argv, env_id)
    register()
    register_gym_id(env_id)
    # rl_zoo3.train builds this class by name (mypy does not let a module's class be replaced)
    rl_zoo3.train.ExperimentManager = MultiAgentExperimentManager  # type: ignore[misc]
    sys.argv = ["python -m sb3_ma3po.zoo train", *argv]
    before = len(interrupts.received())
    # SIGTERM is a Ctrl-C: rl_zoo3 stops training and saves; a second signal does not cut the saves short
    with interrupts.handle_termination(once=True):
        rl_zoo3.train.train()
    if signal.SIGTERM in interrupts.received()[before:]:
        # Saved, but not finished: say so to whoever sent SIGTERM (a scheduler must not take the run as done).
        print("Stopped by SIGTERM (the model and its statistics are saved).", flush=True)
        raise SystemExit(interrupts.exit_code(signal.SIGTERM))


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] not in ("train", "enjoy"):
        print(__doc__)
        raise SystemExit(0 if argv and argv[0] in ("-h", "--help") else 2)
    command, rest = argv[0], argv[1:]
    if command == "train":
        train(rest)
    else:
        from sb3_ma3po.zoo.enjoy import enjoy

        enjoy(rest)


if __name__ == "__main__":
    main()
