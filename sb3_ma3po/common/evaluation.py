"""Evaluation of a team: episodes counted per env copy, returns are team returns."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common import type_aliases
from stable_baselines3.common.vec_env import VecEnv

from sb3_ma3po.common.utils import check_positive_integer
from sb3_ma3po.common.vec_env import find_ma_vec_env
from sb3_ma3po.common.vec_env.indexing import first_row_of_copy


def evaluate_policy(
    model: type_aliases.PolicyPredictor,
    env: VecEnv,
    n_eval_episodes: int = 10,
    deterministic: bool = True,
    render: bool = False,
    callback: Callable[[dict[str, Any], dict[str, Any]], None] | None = None,
    reward_threshold: float | None = None,
    return_episode_rewards: bool = False,
    warn: bool = True,
) -> tuple[float, float] | tuple[list[float], list[int]]:
    """SB3's ``evaluate_policy`` for a :class:`~sb3_ma3po.MultiAgentVecEnv` (possibly wrapped, e.g. VecNormalize).

    SB3's own function counts every *row* as an episode source, so one team episode would be counted
    ``n_agents`` times and the episode targets spread over agents instead of env copies. This one counts
    the episodes of each env copy from its team statistics (``info["episode"]``, unnormalised rewards),
    and reports team returns. Same arguments and return values as SB3's; ``callback`` is called once per
    env copy and step with ``locals()`` holding that copy's ``info`` and ``done``.
    """
    check_positive_integer("n_eval_episodes", n_eval_episodes)  # 0 returned (nan, nan); 2.5 ran 2 or 3 episodes
    ma_env = find_ma_vec_env(env)
    n_envs = ma_env.n_envs
    episode_rewards: list[float] = []
    episode_lengths: list[int] = []
    episode_counts = np.zeros(n_envs, dtype=int)
    episode_count_targets = np.array([(n_eval_episodes + c) // n_envs for c in range(n_envs)], dtype=int)
    observations = env.reset()
    states = None
    episode_starts = np.ones((env.num_envs,), dtype=bool)
    while (episode_counts < episode_count_targets).any():
        actions, states = model.predict(observations, state=states, episode_start=episode_starts, deterministic=deterministic)  # type: ignore[arg-type]
        observations, rewards, dones, infos = env.step(actions)
        episode_starts = dones
        for c in range(n_envs):
            if episode_counts[c] >= episode_count_targets[c]:
                continue
            info = infos[first_row_of_copy(c, ma_env.n_agents)]
            done = bool(dones[first_row_of_copy(c, ma_env.n_agents)])
            if callback is not None:
                callback(locals(), globals())
            if "episode" in info:
                episode_rewards.append(float(info["episode"]["r"]))
                episode_lengths.append(int(info["episode"]["l"]))
                episode_counts[c] += 1
        if render:
            env.render()
    if warn and n_eval_episodes < n_envs:
        warnings.warn(f"Evaluated {n_eval_episodes} episodes on {n_envs} env copies: some copies were not used.")
    mean_reward, std_reward = float(np.mean(episode_rewards)), float(np.std(episode_rewards))
    if reward_threshold is not None:
        assert mean_reward > reward_threshold, f"Mean reward below threshold: {mean_reward:.2f} < {reward_threshold:.2f}"
    if return_episode_rewards:
        return episode_rewards, episode_lengths
    return mean_reward, std_reward


class RandomMultiAgentPolicy:
    """Uniform random actions for every row: the baseline a trained team has to beat (``predict`` only)."""

    def __init__(self, action_space: spaces.Box, seed: int | None = None) -> None:
        self.action_space = action_space
        action_space.seed(seed)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, None]:
        return np.stack([self.action_space.sample() for _ in range(len(observation))]), None
