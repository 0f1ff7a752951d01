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

import argparse
import importlib
import os
import signal
import sys
from typing import Any

import rl_zoo3.train

from sb3_ma3po.zoo import (
    ALGORITHMS,
    MultiAgentExperimentManager,
    ZooSetupError,
    check_env_id,
    hyperparams_folder,
    interrupts,
    register,
    register_gym_id,
    yaml_entries,
)

DEFAULT_ALGO = "ma3po"
DEFAULT_ENV = "PredatorPrey-3a"


class _Parser(Exception):
    """Carries rl_zoo3's parser out of ``rl_zoo3.train.train`` (see :func:`zoo_train_parser`)."""


def zoo_train_parser() -> argparse.ArgumentParser:
    """rl_zoo3's own ``train`` parser, every flag with the default ``argparse.SUPPRESS``.

    rl_zoo3 builds the parser inside ``rl_zoo3.train.train`` and parses at once, so the parser is caught at its
    ``parse_args`` call. The launcher reads the command line with it, so it reads the flags exactly as rl_zoo3 will
    afterwards: abbreviations (``--alg``, ``--conf`` for ``--conf-file``), ``-n0`` and ``--flag=value``, and the last
    value of a repeated flag. A flag that was not given is absent from the namespace, so the launcher can tell
    "not given" from "given with rl_zoo3's default". Call after :func:`~sb3_ma3po.zoo.register`, which adds our
    algorithms to the ``--algo`` choices.

    :return: the parser, named ``python -m sb3_ma3po.zoo train`` in its messages
    """

    def catch(parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> Any:
        raise _Parser(parser)

    parse_args = argparse.ArgumentParser.parse_args
    setattr(argparse.ArgumentParser, "parse_args", catch)  # noqa: B010 (a method: mypy refuses the assignment)
    try:
        rl_zoo3.train.train()
    except _Parser as caught:
        parser: argparse.ArgumentParser = caught.args[0]
    else:  # pragma: no cover - an rl_zoo3 whose train() does not parse its command line
        raise RuntimeError("rl_zoo3.train.train() did not parse a command line: cannot read its flags")
    finally:
        setattr(argparse.ArgumentParser, "parse_args", parse_args)  # noqa: B010
    parser.prog = "python -m sb3_ma3po.zoo train"
    for action in parser._actions:
        action.default = argparse.SUPPRESS
    return parser


def given_flags(argv: list[str]) -> dict[str, Any]:
    """The flags of a ``train`` command line as rl_zoo3 parses them, by destination (``conf_file``, ``n_timesteps``,
    ...), only those given. A command line rl_zoo3 would refuse (an unknown flag, a bad value) exits here with
    argparse's message and status 2."""
    register()
    return vars(zoo_train_parser().parse_args(argv))


def _check_budget(given: dict[str, Any]) -> None:
    """``-n`` below 1 fails naming the flag; -1 (rl_zoo3's default) means the YAML's budget."""
    number = given.get("n_timesteps", -1)
    if number < 1 and number != -1:
        raise SystemExit(f"argument -n/--n-timesteps: must be >= 1 (or -1: the YAML's budget), got {number}")


def _check_eval_sizes(given: dict[str, Any]) -> None:
    """``--n-eval-envs`` and ``--eval-episodes`` below 1 fail naming the flag (not the env's ``n_envs``, later)."""
    for flag, dest in (("--n-eval-envs", "n_eval_envs"), ("--eval-episodes", "eval_episodes")):
        if dest in given and given[dest] < 1:
            raise SystemExit(f"argument {flag}: must be an integer >= 1, got {given[dest]}")


def _check_yaml_entry(conf: str, env_id: str) -> None:
    """The hyperparameter file has an entry for the env: rl_zoo3 says only 'Hyperparameters not found for
    ma3po-<id>' after setting up the run."""
    if not conf.endswith((".yml", ".yaml")) or not os.path.isfile(conf):
        return  # rl_zoo3 reports a missing file or reads a Python module
    entries = list(yaml_entries(conf))
    if env_id not in entries:
        raise SystemExit(
            f"argument --env: {conf} has no entry {env_id!r}; its entries: {', '.join(map(str, entries))}. "
            "Pass -conf FILE with an entry for it (a copy of an entry of the same family is a start)."
        )


def train_argv(argv: list[str]) -> list[str]:
    """rl_zoo3 arguments with our defaults filled in: appended for the flags not given (each flag is read as rl_zoo3
    reads it, :func:`given_flags`), so the user's own values stay as they are.

    ``-conf FOLDER`` (as ``scripts/run_experiments.py --conf`` takes, e.g. ``zoo_hyperparams/thesis``) means
    ``FOLDER/<algo>.yml``.
    """
    argv = list(argv)
    given = given_flags(argv)
    algo = given.get("algo")
    if algo is None:
        algo = DEFAULT_ALGO
        argv += ["--algo", algo]
    if "env" not in given:
        argv += ["--env", DEFAULT_ENV]
    conf = given.get("conf_file")
    if conf is None:
        if algo not in ALGORITHMS:  # rl_zoo3 lists SB3's algorithms too; there are no YAMLs of them here
            raise SystemExit(
                f"argument --algo: {algo!r} has no zoo_hyperparams/{algo}.yml; this launcher's algorithms are "
                f"{', '.join(ALGORITHMS)} (pass -conf FILE for your own hyperparameters; SB3's own algorithms on "
                "single-agent envs: python -m rl_zoo3.train)"
            )
        argv += ["-conf", str(hyperparams_folder() / f"{algo}.yml")]
    elif os.path.isdir(conf):
        path = os.path.join(conf, f"{algo}.yml")
        if not os.path.isfile(path):
            raise SystemExit(f"argument -conf/--conf-file: the folder {conf} has no {algo}.yml")
        argv += ["-conf", path]
    if "tensorboard_log" not in given:
        argv += ["-tb", f"{given.get('log_folder', 'logs')}/tensorboard"]
    if "num_threads" not in given and given.get("device", "auto") in ("cpu", "auto"):
        # One torch thread: the networks are small, and with more threads several runs (or Optuna workers) on a
        # few cores thrash — measured 6x slower with two 2-thread workers on 2 cores.
        argv += ["--num-threads", "1"]
    return argv


def train(argv: list[str]) -> None:
    argv = train_argv(argv)
    given = given_flags(argv)
    env_id = given["env"]
    _check_budget(given)
    _check_eval_sizes(given)
    for module in given.get("gym_packages", []):  # before the id check: they may register_env the id
        importlib.import_module(module)
    try:
        check_env_id(env_id)
    except ValueError as error:  # an unknown id, or a MaMuJoCo scenario / partition that does not exist
        raise SystemExit(f"argument --env: {error}") from None
    _check_yaml_entry(given["conf_file"], env_id)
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
        try:
            train(rest)
        except ZooSetupError as error:  # refused before training: one line, as argparse does a bad flag
            if given_flags(rest).get("verbose", 1) >= 2:
                raise
            raise SystemExit(f"python -m sb3_ma3po.zoo train: error: {error} (--verbose 2 shows the traceback)") from None
    else:
        from sb3_ma3po.zoo.enjoy import enjoy

        enjoy(rest)


if __name__ == "__main__":
    main()
