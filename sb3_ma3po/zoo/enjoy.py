"""``python -m sb3_ma3po.zoo enjoy``: load a trained team from the zoo's log folder, evaluate it, record it.

rl_zoo3's own ``enjoy`` loop reads one reward and one ``done`` per step, which a multi-agent VecEnv (a row
per agent) does not give; this command keeps its flags and folder layout (``get_model_path``,
``config.yml``, ``vecnormalize.pkl``) and evaluates the **team** return per env copy.
"""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np
import torch as th
import yaml
from huggingface_sb3 import EnvironmentName
from rl_zoo3.utils import ALGOS, StoreDict, get_model_path, get_saved_hyperparams
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, VecVideoRecorder

from sb3_ma3po.common.evaluation import evaluate_policy
from sb3_ma3po.common.vec_env import make_ma_vec_env


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sb3_ma3po.zoo enjoy", description=__doc__)
    p.add_argument("--env", type=EnvironmentName, default="PredatorPrey-3a", help="env id")
    p.add_argument("-f", "--folder", default="logs", help="log folder of the zoo")
    p.add_argument("--algo", default="ma3po", choices=sorted(ALGOS), help="algorithm")
    p.add_argument("--exp-id", type=int, default=0, help="experiment id (0: latest, -1: no exp folder)")
    p.add_argument("--load-best", action="store_true", help="load best_model.zip (saved by the evaluation)")
    p.add_argument("--load-checkpoint", type=int, help="load rl_model_<N>_steps.zip (N joint env steps)")
    p.add_argument("--load-last-checkpoint", action="store_true", help="load the last checkpoint")
    p.add_argument("--n-eval-episodes", type=int, default=10, help="team episodes to evaluate")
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
    p.add_argument("--no-render", action="store_true", help="accepted for rl_zoo3 compatibility (nothing is shown)")
    return p


def _env_kwargs(
    log_path: str, env_name: EnvironmentName, saved: dict[str, Any], overrides: dict[str, Any] | None
) -> dict[str, Any]:
    env_kwargs = dict(saved.pop("env_kwargs", None) or {})
    args_path = os.path.join(log_path, env_name, "args.yml")
    if os.path.isfile(args_path):
        with open(args_path) as file:
            train_args = yaml.load(file, Loader=yaml.UnsafeLoader)
        env_kwargs.update(train_args.get("env_kwargs") or {})
    env_kwargs.update(overrides or {})
    return env_kwargs


def _make_env(
    env_id: str, n_envs: int, seed: int, env_kwargs: dict[str, Any], hyperparams: dict, stats_path: str | None
) -> VecEnv:
    env: VecEnv = make_ma_vec_env(env_id, n_envs=n_envs, seed=seed, **env_kwargs)
    if stats_path is not None and hyperparams.get("normalize"):
        path = os.path.join(stats_path, "vecnormalize.pkl")
        if os.path.exists(path):
            env = VecNormalize.load(path, env)
            env.training = False
            env.norm_reward = hyperparams["normalize_kwargs"].get("norm_reward", False)
    return env


def enjoy(argv: list[str] | None = None) -> dict[str, Any]:
    """Evaluate (and optionally record) a trained team; returns the episode returns and the video path."""
    from sb3_ma3po.zoo import register

    register()  # our algorithms in rl_zoo3's ALGOS (the --algo choices)
    args = parser().parse_args(argv)
    env_name: EnvironmentName = args.env
    name_prefix, model_path, log_path = get_model_path(
        args.exp_id, args.folder, args.algo, env_name, args.load_best, args.load_checkpoint, args.load_last_checkpoint
    )
    print(f"Loading {model_path}")
    set_random_seed(args.seed)
    stats_path = os.path.join(log_path, env_name)
    hyperparams, maybe_stats_path = get_saved_hyperparams(stats_path, norm_reward=args.norm_reward, test_mode=True)
    env_kwargs = _env_kwargs(log_path, env_name, hyperparams, args.env_kwargs)
    env = _make_env(env_name.gym_id, args.n_envs, args.seed, env_kwargs, hyperparams, maybe_stats_path)
    custom_objects = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}
    from sb3_ma3po.zoo import OFF_POLICY

    kwargs = {"buffer_size": 1} if args.algo in OFF_POLICY else {}  # no replay memory to evaluate
    model = ALGOS[args.algo].load(model_path, env=env, custom_objects=custom_objects, device=args.device, **kwargs)
    deterministic = not args.stochastic
    returns, lengths = evaluate_policy(
        model, env, n_eval_episodes=args.n_eval_episodes, deterministic=deterministic, return_episode_rewards=True
    )
    print(
        f"{len(returns)} team episodes ({'deterministic' if deterministic else 'stochastic'} actions): "
        f"team return {np.mean(returns):.2f} +/- {np.std(returns):.2f}, length {np.mean(lengths):.1f}"
    )
    env.close()
    result: dict[str, Any] = {"returns": returns, "lengths": lengths, "video": None}
    if args.record:
        result["video"] = record(
            model, env_name.gym_id, args, env_kwargs, hyperparams, maybe_stats_path, log_path, name_prefix
        )
        print(f"Video: {result['video']}")
    return result


def record(
    model: Any,
    env_id: str,
    args: argparse.Namespace,
    env_kwargs: dict[str, Any],
    hyperparams: dict,
    stats_path: str | None,
    log_path: str,
    name_prefix: str,
) -> str:
    """Roll the team out for ``--video-length`` steps in one env copy and write an mp4 (SB3's VecVideoRecorder)."""
    folder = os.path.abspath(args.video_folder or os.path.join(log_path, "videos"))
    if "DISPLAY" not in os.environ:
        os.environ.setdefault("MUJOCO_GL", "egl")  # MuJoCo's off-screen rendering on a headless machine
    env = _make_env(env_id, 1, args.seed, {**env_kwargs, "render_mode": "rgb_array"}, hyperparams, stats_path)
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
