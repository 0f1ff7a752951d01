"""What a run's kept checkpoints (``keep_checkpoints``) do: from fresh starts, and when training resumes from one.

- :func:`first_episodes`: each env copy's first episode, followed for a number of steps (how a policy starts);
- :func:`resume_variant`: train on from a kept checkpoint with some hyperparameters changed, a few iterations,
  and after each iteration the approximate KL of its policy phase and the share of fresh starts that fall.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch as th

from sb3_ma3po.experiments.runner import kept_checkpoints, load_run_model


def first_episodes(model: Any, env: Any, max_steps: int, deterministic: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Each env copy's first episode after a reset, followed for at most ``max_steps`` steps, the actions sampled
    (as in training) unless ``deterministic``: its length (``max_steps`` if it went on) and its team return over
    those steps."""
    from sb3_ma3po.common.vec_env import find_ma_vec_env

    n_agents = find_ma_vec_env(env).n_agents
    obs = env.reset()
    n_copies = len(obs) // n_agents
    lengths = np.full(n_copies, max_steps)
    returns = np.zeros(n_copies)
    alive = np.ones(n_copies, dtype=bool)
    for step in range(max_steps):
        actions, _ = model.predict(obs, deterministic=deterministic)
        obs, rewards, dones, _ = env.step(actions)
        team_rewards = np.asarray(rewards).reshape(n_copies, n_agents)[:, 0]  # every agent's row has the team reward
        returns += np.where(alive, team_rewards, 0.0)
        ended = np.asarray(dones).reshape(n_copies, n_agents)[:, 0] & alive
        lengths[ended] = step + 1
        alive &= ~ended
        if not alive.any():
            break
    return lengths, returns


def start_falls(
    model: Any, manager: Any, stats_env: Any, episodes: int, max_steps: int, torch_seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`first_episodes` (lengths, returns) of ``episodes`` copies of the run's evaluation env (always the same
    seeds), with the normalisation statistics of ``stats_env`` (the env the model was loaded on) frozen, and
    ``torch_seed`` for the actions."""
    from stable_baselines3.common.vec_env import sync_envs_normalization

    env = manager.create_envs(episodes, eval_env=True)
    sync_envs_normalization(stats_env, env)  # as the runner's evaluations do
    th.manual_seed(torch_seed)
    found = first_episodes(model, env, max_steps)
    env.close()
    return found


def resume_variant(
    run: str | Path,
    steps: int,
    variant: dict[str, Any],
    seed: int,
    iterations: int = 4,
    episodes: int = 64,
    max_steps: int = 100,
) -> list[dict[str, float]]:
    """Train on from the kept checkpoint at ``steps`` of ``run`` for ``iterations`` iterations, with the
    hyperparameters of ``variant`` given to ``load`` (``{}``: as the run had them) and ``seed`` for the
    env copies and the model's randomness. After each iteration: the approximate KL of its policy phase and the
    share of ``episodes`` fresh starts (:func:`start_falls`) that end within ``max_steps`` steps.

    The resumed iterations are not the run's own (the env copies start afresh): several seeds give the spread of
    what may follow the checkpoint.
    """
    from stable_baselines3.common.logger import Logger

    kept = kept_checkpoints(run)
    if steps not in kept:
        raise ValueError(f"steps={steps}: no kept checkpoint of {run} at that step; kept: {list(kept)}")
    model_path, stats = kept[steps]
    model, env, manager = load_run_model(run, model_path, stats, overrides=variant)
    if not hasattr(model, "rollout_buffer"):
        env.close()
        raise ValueError(f"run={str(run)!r}: a run of an on-policy algorithm (MA3PO, MAPPO, IPPO), got {type(model).__name__}")
    model.set_random_seed(seed)
    env.seed(seed)
    model._last_obs = env.reset()
    model.set_logger(Logger(None, []))  # what the phase records is read from it, nothing written
    rollout = model.n_steps * model.rollout_buffer.n_envs  # in num_timesteps' unit: joint steps (MAPPO), rows (IPPO)
    found = []
    for iteration in range(iterations):
        model.learn(rollout, reset_num_timesteps=False)
        lengths, _ = start_falls(model, manager, env, episodes, max_steps)
        th.manual_seed(seed * 1000 + iteration + 1)  # start_falls set the torch seed: the training's own again
        kl = model.logger.name_to_value.get("train/approx_kl", float("nan"))
        found.append({"approx_kl": float(kl), "falls": float((lengths < max_steps).mean())})
    env.close()
    return found
