"""What an algorithm knows of its team, shared by every algorithm of the package."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.type_aliases import GymEnv

from sb3_ma3po.common.vec_env import MultiAgentVecEnv, find_ma_vec_env


class TeamMixin:
    """Agent count and sizes, taken from the env at creation, saved with the model, checked on new envs."""

    n_agents: int | None
    n_env_copies: int | None

    @staticmethod
    def _ma_env_of(env: GymEnv) -> MultiAgentVecEnv:
        try:
            return find_ma_vec_env(env)  # type: ignore[arg-type]
        except TypeError:
            raise TypeError(
                f"This algorithm needs a multi-agent env, got {type(env).__name__}: build it with "
                "sb3_ma3po.make_ma_vec_env(env_id_or_parallel_env_factory, n_envs=...) (it may be wrapped, e.g. "
                "in VecNormalize). For single-agent envs use SB3's own algorithms."
            ) from None

    def _set_team(self, ma_env: MultiAgentVecEnv | None) -> None:
        self.n_agents = ma_env.n_agents if ma_env else None
        self.n_env_copies = ma_env.n_envs if ma_env else None
        self.agent_names = ma_env.agent_names if ma_env else None
        self.agent_obs_dims = ma_env.padding.obs_dims if ma_env else None
        self.agent_act_dims = ma_env.padding.act_dims if ma_env else None
        self.state_dim = ma_env.state_dim if ma_env else None
        self.action_mask = ma_env.action_mask if ma_env else None

    def _check_team(self, env: GymEnv) -> MultiAgentVecEnv:
        ma_env = self._ma_env_of(env)
        saved = (self.n_agents, tuple(self.agent_obs_dims or ()), tuple(self.agent_act_dims or ()), self.state_dim)
        given = (ma_env.n_agents, ma_env.padding.obs_dims, ma_env.padding.act_dims, ma_env.state_dim)
        if saved != given:
            raise ValueError(
                "The env does not fit this model: the model has (n_agents, observation sizes, action sizes, state size) "
                f"= {saved}, the env has {given}."
            )
        self.n_env_copies = ma_env.n_envs
        return ma_env

    def set_env(self, env: GymEnv, force_reset: bool = True) -> None:
        self._check_team(env)
        super().set_env(env, force_reset)  # type: ignore[misc]

    def _predict_team(self, observation: Any, state: Any, episode_start: Any, deterministic: bool) -> tuple[Any, Any]:
        """``predict`` on VecEnv rows, or on a PettingZoo dict ``{agent: observation}`` of one env copy."""
        if not isinstance(observation, dict):
            return self.policy.predict(observation, state, episode_start, deterministic)  # type: ignore[attr-defined]
        missing = set(self.agent_names or ()) - set(observation)
        if missing:
            raise ValueError(f"predict needs an observation for every agent; missing {sorted(missing)}.")
        rows = np.zeros((self.n_agents, self.observation_space.shape[0]), dtype=np.float32)  # type: ignore[attr-defined]
        for k, (agent, dim) in enumerate(zip(self.agent_names, self.agent_obs_dims)):  # type: ignore[arg-type]
            rows[k, :dim] = observation[agent]
        actions, _ = self.policy.predict(rows, deterministic=deterministic)  # type: ignore[attr-defined]
        return {agent: actions[k, :dim] for k, (agent, dim) in enumerate(zip(self.agent_names, self.agent_act_dims))}, None  # type: ignore[arg-type]
