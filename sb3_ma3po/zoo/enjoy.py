"""``python -m sb3_ma3po.zoo enjoy``: load a trained team from the zoo's log folder, evaluate it, record it.

rl_zoo3's own ``enjoy`` loop reads one reward and one ``done`` per step, which a multi-agent VecEnv (a row
per agent) does not give; this command keeps its flags and folder layout (``get_model_path``,
``config.yml``, ``vecnormalize.pkl``) and evaluates the **team** return per env copy. Every flag of
``python -m rl_zoo3.enjoy`` is accepted: ``-n`` runs that many joint env steps instead of
``--n-eval-episodes`` episodes; ``--num-threads``, ``--verbose``, ``--reward-log`` and ``--gym-packages``
do what they do there; ``--no-render``, ``--custom-objects`` and ``--progress`` change nothing here (nothing
is shown on screen, ``--record`` writes a video; models always load with the custom objects; evaluations
print a summary instead of a bar). A checkpoint (``--load-checkpoint``, ``--load-last-checkpoint``) or
``--load-best`` is evaluated with the ``VecNormalize`` statistics saved with it.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import math
import os
import re
import time
import warnings
from typing import Any, cast

import numpy as np
import torch as th
import yaml
from huggingface_sb3 import EnvironmentName
from rl_zoo3.utils import ALGOS, StoreDict, get_latest_run_id, get_model_path, get_saved_hyperparams
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, VecVideoRecorder

from sb3_ma3po.common.evaluation import evaluate_policy
from sb3_ma3po.common.monitor import MONITOR_FILE
from sb3_ma3po.common.vec_env import find_ma_vec_env, make_ma_vec_env

DEFAULT_EPISODES = 10


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sb3_ma3po.zoo enjoy", description=__doc__)
    p.add_argument("--env", type=EnvironmentName, default="PredatorPrey-3a", help="env id")
    p.add_argument("-f", "--folder", default="logs", help="log folder of the zoo")
    p.add_argument("--algo", default="ma3po", choices=sorted(ALGOS), help="algorithm")
    p.add_argument("--exp-id", type=int, default=0, help="experiment id (0: latest, -1: no exp folder)")
    p.add_argument("--load-best", action="store_true", help="load best_model.zip (saved by the evaluation)")
    p.add_argument("--load-checkpoint", type=int, help="load rl_model_<N>_steps.zip (N joint env steps)")
    p.add_argument("--load-last-checkpoint", action="store_true", help="load the last checkpoint")
    p.add_argument("--n-eval-episodes", type=int, default=None, help=f"team episodes to evaluate (default {DEFAULT_EPISODES})")
    p.add_argument(
        "-n",
        "--n-timesteps",
        type=int,
        default=None,
        help="instead of --n-eval-episodes: run this many joint env steps (rounded up to a step of every copy) "
        "and report the team episodes that end in them (rl_zoo3's -n)",
    )
    p.add_argument("--n-envs", type=int, default=1, help="env copies for the evaluation")
    p.add_argument("--stochastic", action="store_true", help="sample actions (default: deterministic)")
    p.add_argument(
        "--deterministic", action="store_true", help="deterministic actions (the default; for rl_zoo3 compatibility)"
    )
    p.add_argument("--norm-reward", action="store_true", help="normalise rewards if trained with VecNormalize")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--device", default="auto")
    p.add_argument(
        "--env-kwargs", type=str, nargs="+", action=StoreDict, help="env keyword arguments (override the saved ones)"
    )
    p.add_argument("--record", action="store_true", help="record a video of the team (rgb_array rendering)")
    p.add_argument("--video-folder", default=None, help="where to write the video (default: <run folder>/videos)")
    p.add_argument("--video-length", type=int, default=200, help="video length in env steps")
    p.add_argument("--no-render", action="store_true", help="rl_zoo3's flag; nothing is shown on screen anyway (--record)")
    p.add_argument("--num-threads", type=int, default=-1, help="PyTorch threads (-1: leave PyTorch's default)")
    p.add_argument("--verbose", type=int, default=1, help="0: print nothing, 1: the loaded model and the result")
    p.add_argument(
        "--reward-log", default="", help=f"folder to write the evaluated team episodes to ({MONITOR_FILE}, SB3's format)"
    )
    p.add_argument(
        "--gym-packages", type=str, nargs="+", default=[], help="modules to import first (e.g. ones that register env ids)"
    )
    p.add_argument("--custom-objects", action="store_true", help="rl_zoo3's flag; models always load with custom objects here")
    p.add_argument("-P", "--progress", action="store_true", help="rl_zoo3's flag; no progress bar here (a summary is printed)")
    return p


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    """The parsed flags, with the checks that name the flag at fault."""
    p = parser()
    args = p.parse_args(argv)
    if args.n_timesteps is not None and args.n_eval_episodes is not None:
        p.error("argument -n/--n-timesteps: not allowed with --n-eval-episodes (steps or episodes, choose one)")
    for name in ("n_timesteps", "n_eval_episodes", "n_envs", "video_length"):
        value = getattr(args, name)
        if value is not None and value < 1:
            flag = "-n/--n-timesteps" if name == "n_timesteps" else f"--{name.replace('_', '-')}"
            p.error(f"argument {flag}: must be >= 1, got {value}")
    if args.n_timesteps is None and args.n_eval_episodes is None:
        args.n_eval_episodes = DEFAULT_EPISODES
    return args


def stats_file(model_path: str, stats_path: str | None) -> str | None:
    """The ``VecNormalize`` statistics that go with ``model_path``: a checkpoint's own, the best model's own, else
    the run's ``vecnormalize.pkl`` (also for runs saved before checkpoints carried their statistics)."""
    from sb3_ma3po.zoo import BEST_VECNORMALIZE, checkpoint_vecnormalize_path

    own = checkpoint_vecnormalize_path(model_path)
    if os.path.basename(model_path) == "best_model.zip":
        own = os.path.join(os.path.dirname(model_path), BEST_VECNORMALIZE)
    if own is not None and os.path.isfile(own):
        return own
    if stats_path is None:
        return None
    path = os.path.join(stats_path, "vecnormalize.pkl")
    if own is not None and os.path.isfile(path):
        warnings.warn(f"{own} not found (a run from before checkpoints carried their statistics): using {path}", stacklevel=2)
    return path if os.path.isfile(path) else None


def _env_kwargs(
    log_path: str, env_name: EnvironmentName, saved: dict[str, Any], overrides: dict[str, Any] | None
) -> dict[str, Any]:
    env_kwargs = dict(saved.pop("env_kwargs", None) or {})
    env_kwargs.update(_train_args(log_path, env_name).get("env_kwargs") or {})
    env_kwargs.update(overrides or {})
    return env_kwargs


def _train_args(log_path: str, env_name: EnvironmentName) -> dict[str, Any]:
    """The run's ``train`` command line as rl_zoo3 saved it (``<run>/<env>/args.yml``), ``{}`` without one."""
    args_path = os.path.join(log_path, env_name, "args.yml")
    if not os.path.isfile(args_path):
        return {}
    with open(args_path) as file:
        return dict(yaml.load(file, Loader=yaml.UnsafeLoader) or {})


def _make_env(env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any], hyperparams: dict, stats: str | None) -> VecEnv:
    env: VecEnv = make_ma_vec_env(env_id, n_envs=n_envs, seed=seed, **env_kwargs)
    if stats is not None and hyperparams.get("normalize"):
        env = VecNormalize.load(stats, env)
        env.training = False
        env.norm_reward = hyperparams["normalize_kwargs"].get("norm_reward", False)
    return env


def run_steps(model: Any, env: VecEnv, n_timesteps: int, deterministic: bool) -> tuple[list[float], list[int]]:
    """Step every copy ``ceil(n_timesteps / n_envs)`` times; the team returns and lengths of the episodes that end."""
    ma_env = find_ma_vec_env(env)
    returns: list[float] = []
    lengths: list[int] = []
    obs = env.reset()
    with th.no_grad():
        for _ in range(math.ceil(n_timesteps / ma_env.n_envs)):
            actions, _ = model.predict(obs, deterministic=deterministic)
            obs, _, _, infos = env.step(actions)
            for info in infos:
                if "episode" in info:  # once per team episode, in the copy's first row
                    returns.append(float(info["episode"]["r"]))
                    lengths.append(int(info["episode"]["l"]))
    return returns, lengths


def _has_model(folder: str) -> bool:
    """Whether a run folder holds any model zip (final, best or checkpoint)."""
    return os.path.isdir(folder) and any(name.endswith(".zip") for name in os.listdir(folder))


def _check_run(args: argparse.Namespace, env_name: EnvironmentName) -> None:
    """The run folder ``--exp-id`` names, and with ``--load-checkpoint`` that checkpoint, exist; else fail naming the
    flag and what is there (rl_zoo3 asserts, or says only that no model was found)."""
    exp_id = args.exp_id if args.exp_id != 0 else get_latest_run_id(os.path.join(args.folder, args.algo), env_name)
    log_path = (
        os.path.join(args.folder, args.algo, f"{env_name}_{exp_id}") if exp_id > 0 else os.path.join(args.folder, args.algo)
    )
    if not os.path.isdir(log_path):
        raise SystemExit(
            f"-f {args.folder} --algo {args.algo} --env {env_name} --exp-id {args.exp_id}: no run folder {log_path}"
        )
    if args.exp_id == 0 and exp_id > 0 and not _has_model(log_path):  # rl_zoo3 makes the folder before training
        algo_folder = os.path.join(args.folder, args.algo)
        earlier = [i for i in range(exp_id - 1, 0, -1) if _has_model(os.path.join(algo_folder, f"{env_name}_{i}"))]
        raise SystemExit(
            f"-f {args.folder} --algo {args.algo} --env {env_name}: the latest run folder {log_path} holds no model (a "
            f"run that failed before saving?); "
            + (f"pick one that does with --exp-id: {', '.join(map(str, earlier))}" if earlier else "no earlier run has one")
        )
    if args.load_best and not os.path.isfile(os.path.join(log_path, "best_model.zip")):
        evaluated = os.path.isfile(os.path.join(log_path, "evaluations.npz"))
        raise SystemExit(
            f"argument --load-best: no best_model.zip in {log_path}; the evaluations during training write it "
            + (
                "(this run has evaluations, but no best model: a run stopped during its first one?)"
                if evaluated
                else "and this run had none: train with --eval-freq N below the budget (rl_zoo3's default is "
                "every 25000 joint steps), or drop --load-best for the final model"
            )
        )
    if args.load_checkpoint is not None and not os.path.isfile(
        os.path.join(log_path, f"rl_model_{args.load_checkpoint}_steps.zip")
    ):
        pattern = re.compile(r"rl_model_(\d+)_steps\.zip")
        steps = sorted(int(m.group(1)) for m in map(pattern.fullmatch, os.listdir(log_path)) if m)
        raise SystemExit(
            f"argument --load-checkpoint: no rl_model_{args.load_checkpoint}_steps.zip in {log_path}; "
            f"its checkpoints: {', '.join(map(str, steps)) or 'none'}"
        )
    from sb3_ma3po.zoo import check_env_id

    try:
        check_env_id(env_name.gym_id)
    except ValueError as error:  # an id of the user's own, registered by a module at train time
        modules = _train_args(log_path, env_name).get("gym_packages") or []
        trained_with = f" This run was trained with --gym-packages {' '.join(modules)}." if modules else ""
        raise SystemExit(f"argument --env: {error}{trained_with}") from None


def enjoy(argv: list[str] | None = None) -> dict[str, Any]:
    """Evaluate (and optionally record) a trained team; returns the episode returns and the video path."""
    from sb3_ma3po.zoo import register

    register()  # our algorithms in rl_zoo3's ALGOS (the --algo choices)
    args = parse_args(argv)
    for module in args.gym_packages:
        importlib.import_module(module)
    if args.num_threads > 0:
        th.set_num_threads(args.num_threads)
    say = print if args.verbose > 0 else (lambda *_, **__: None)
    env_name: EnvironmentName = args.env
    with contextlib.redirect_stdout(io.StringIO()) if args.verbose <= 0 else contextlib.nullcontext():  # its prints
        _check_run(args, env_name)
        try:
            name_prefix, model_path, log_path = get_model_path(
                args.exp_id, args.folder, args.algo, env_name, args.load_best, args.load_checkpoint, args.load_last_checkpoint
            )
        except ValueError as error:  # no final model / best model / checkpoint
            raise SystemExit(f"-f {args.folder} --algo {args.algo} --env {env_name}: {error}") from None
    say(f"Loading {model_path}")
    set_random_seed(args.seed)
    stats_path = os.path.join(log_path, env_name)
    hyperparams, maybe_stats_path = get_saved_hyperparams(stats_path, norm_reward=args.norm_reward, test_mode=True)
    stats = stats_file(model_path, maybe_stats_path) if hyperparams.get("normalize") else None
    if stats is not None:
        say(f"Normalisation: {stats}")
    env_kwargs = _env_kwargs(log_path, env_name, hyperparams, args.env_kwargs)
    env = _make_env(env_name.gym_id, args.n_envs, args.seed, env_kwargs, hyperparams, stats)
    custom_objects = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    from sb3_ma3po.zoo import OFF_POLICY

    kwargs: dict[str, Any] = {"buffer_size": 1} if args.algo in OFF_POLICY else {}  # no replay memory to evaluate
    model = ALGOS[args.algo].load(model_path, env=env, custom_objects=custom_objects, device=args.device, **kwargs)
    deterministic = not args.stochastic
    start = time.time()
    if args.n_timesteps is not None:
        returns, lengths = run_steps(model, env, args.n_timesteps, deterministic)
        what = f"{math.ceil(args.n_timesteps / args.n_envs) * args.n_envs} joint env steps, {len(returns)} team episodes ended"
    else:
        returns, lengths = cast(
            "tuple[list[float], list[int]]",  # what return_episode_rewards=True returns
            evaluate_policy(
                model, env, n_eval_episodes=args.n_eval_episodes, deterministic=deterministic, return_episode_rewards=True
            ),
        )
        what = f"{len(returns)} team episodes"
    mode = "deterministic" if deterministic else "stochastic"
    if returns:
        summary = f"team return {np.mean(returns):.2f} +/- {np.std(returns):.2f}, length {np.mean(lengths):.1f}"
        say(f"{what} ({mode} actions): {summary}")
    else:
        say(f"{what} ({mode} actions): no team episode ended (raise -n)")
    result: dict[str, Any] = {"returns": returns, "lengths": lengths, "video": None, "vecnormalize": stats, "obs_rms": None}
    if isinstance(env, VecNormalize):
        result["obs_rms"] = env.obs_rms  # the statistics the team was evaluated with
    env.close()
    if args.reward_log:
        result["reward_log"] = write_reward_log(args.reward_log, returns, lengths, start, env_name.gym_id)
        say(f"Team episodes: {result['reward_log']}")
    if args.record:
        result["video"] = record(model, env_name.gym_id, args, env_kwargs, hyperparams, stats, log_path, name_prefix)
        say(f"Video: {result['video']}")
    return result


def write_reward_log(folder: str, returns: list[float], lengths: list[int], start: float, env_id: str) -> str:
    """The evaluated team episodes as ``<folder>/team.monitor.csv`` (SB3's monitor format; rl_zoo3's --reward-log)."""
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, MONITOR_FILE)
    writer = ResultsWriter(path, header={"t_start": start, "env_id": env_id})
    for r, length in zip(returns, lengths):
        writer.write_row({"r": r, "l": length, "t": round(time.time() - start, 6)})
    writer.close()
    return path


def record(
    model: Any,
    env_id: str,
    args: argparse.Namespace,
    env_kwargs: dict[str, Any],
    hyperparams: dict,
    stats: str | None,
    log_path: str,
    name_prefix: str,
) -> str:
    """Roll the team out for ``--video-length`` steps in one env copy and write an mp4 (SB3's VecVideoRecorder)."""
    folder = os.path.abspath(args.video_folder or os.path.join(log_path, "videos"))
    if "DISPLAY" not in os.environ:
        os.environ.setdefault("MUJOCO_GL", "egl")  # MuJoCo's off-screen rendering on a headless machine
    env = _make_env(env_id, 1, args.seed, {**env_kwargs, "render_mode": "rgb_array"}, hyperparams, stats)
    env = VecVideoRecorder(
        env, folder, record_video_trigger=lambda step: step == 0, video_length=args.video_length, name_prefix=name_prefix
    )
    obs = env.reset()
    with th.no_grad():
        for _ in range(args.video_length + 1):
            actions, _ = model.predict(obs, deterministic=not args.stochastic)
            obs, _, _, _ = env.step(actions)
    path = env.video_path
    env.close()
    return path
