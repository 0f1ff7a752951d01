"""The replay buffer of the off-policy baselines: joint transitions of the whole team."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import BaseBuffer, ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_ma3po.common.off_policy.type_aliases import MultiAgentReplayBufferSamples


class MultiAgentReplayBuffer(ReplayBuffer):
    """Replay buffer of joint transitions: every agent's observation and action, the global state before and
    after, the team reward and a truncation-aware ``done``.

    ``done`` is 1 only for terminations; at a time limit it is 0 and the next observation / state are the
    terminal ones, so targets bootstrap through time limits (SB3's ``handle_timeout_termination``).
    ``buffer_size`` counts joint transitions. Observations and rewards are stored unnormalised and
    normalised at sampling time when the env is a ``VecNormalize`` (as SB3 does).

    :param buffer_size: capacity in joint transitions
    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param device: PyTorch device
    :param n_agents: number of agents
    :param state_dim: size of the global state
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_agents: int = 1,
        state_dim: int = 1,
    ):
        BaseBuffer.__init__(self, buffer_size, observation_space, action_space, device, n_envs=1)
        self.n_agents, self.state_dim = n_agents, state_dim
        self.handle_timeout_termination = True  # what SB3's load_replay_buffer looks for
        per_agent = (buffer_size, n_agents)
        self.observations = np.zeros((*per_agent, *self.obs_shape), dtype=np.float32)
        self.next_observations = np.zeros_like(self.observations)
        self.actions = np.zeros((*per_agent, self.action_dim), dtype=np.float32)
        self.states = np.zeros((buffer_size, state_dim), dtype=np.float32)
        self.next_states = np.zeros_like(self.states)
        self.rewards = np.zeros(buffer_size, dtype=np.float32)
        self.dones = np.zeros(buffer_size, dtype=np.float32)

    def add_joint(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        actions: np.ndarray,
        states: np.ndarray,
        next_states: np.ndarray,
        rewards: np.ndarray,
        dones: np.ndarray,
    ) -> None:
        """Store one step of ``E`` env copies: per agent ``(E, n_agents, ...)``, per copy ``(E, ...)``."""
        n = len(rewards)
        idx = (self.pos + np.arange(n)) % self.buffer_size
        self.observations[idx] = obs
        self.next_observations[idx] = next_obs
        self.actions[idx] = actions
        self.states[idx] = states
        self.next_states[idx] = next_states
        self.rewards[idx] = rewards
        self.dones[idx] = dones
        if self.pos + n >= self.buffer_size:
            self.full = True
        self.pos = (self.pos + n) % self.buffer_size

    def add(self, *args: Any, **kwargs: Any) -> None:
        raise TypeError("MultiAgentReplayBuffer stores joint transitions: use add_joint.")

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> MultiAgentReplayBufferSamples:  # type: ignore[override]
        upper = self.buffer_size if self.full else self.pos
        return self._get_samples(np.random.randint(0, upper, size=batch_size), env)

    def _get_samples(self, batch_inds: np.ndarray, env: VecNormalize | None = None) -> MultiAgentReplayBufferSamples:  # type: ignore[override]
        obs, next_obs, rewards = self.observations[batch_inds], self.next_observations[batch_inds], self.rewards[batch_inds]
        if env is not None:
            obs, next_obs = env.normalize_obs(obs), env.normalize_obs(next_obs)
            rewards = env.normalize_reward(rewards).astype(np.float32)
        data = (
            obs,
            self.actions[batch_inds],
            next_obs,
            self.states[batch_inds],
            self.next_states[batch_inds],
            rewards,
            self.dones[batch_inds],
        )
        return MultiAgentReplayBufferSamples(*(self.to_torch(np.asarray(x, dtype=np.float32)) for x in data))
