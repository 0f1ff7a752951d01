"""The multi-agent rollout buffer: per-agent data, the global state, and two advantage estimates."""

from __future__ import annotations

from collections.abc import Generator

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_ma3po.common.type_aliases import MultiAgentRolloutBufferSamples


def generalized_advantages(
    rewards: np.ndarray,
    values: np.ndarray,
    next_non_terminal: np.ndarray,
    last_values: np.ndarray,
    gamma: float,
    gae_lambda: float,
) -> np.ndarray:
    """GAE(λ) (Schulman et al. 2016) over the first axis (time).

    :param rewards: ``(T, ...)`` rewards, time-limit bootstraps already added
    :param values: ``(T, ...)`` value estimates of the visited states
    :param next_non_terminal: ``(T, ...)`` 0 where step ``t`` ended an episode, else 1 (broadcastable)
    :param last_values: ``(...)`` value of the observation after the last step
    :return: ``(T, ...)`` advantages; the returns are ``advantages + values``
    """
    advantages = np.zeros_like(values)
    last_gae_lam = np.zeros_like(last_values)
    next_values = last_values
    for step in reversed(range(len(rewards))):
        delta = rewards[step] + gamma * next_values * next_non_terminal[step] - values[step]
        last_gae_lam = delta + gamma * gae_lambda * next_non_terminal[step] * last_gae_lam
        advantages[step] = last_gae_lam
        next_values = values[step]
    return advantages


class MultiAgentRolloutBuffer(RolloutBuffer):
    """Rollout buffer of MA3PO / MAPPO: ``buffer_size`` steps of ``n_envs`` env copies of ``n_agents`` agents.

    Per agent ``(T, n_envs, n_agents, ...)``: observations, actions, log-probabilities, proxy values and the
    intrinsic rewards; per copy ``(T, n_envs, ...)``: the global state, the team reward, the centralised
    value. Two advantage estimates:

    - extrinsic GAE from the centralised critic ``V(s)`` on the team reward
      (:meth:`compute_returns_and_advantage`, at the end of the rollout);
    - proxy GAE per agent from ``V^proxy(z)`` on ``r + λ·r_in`` (eq. 3.2 of the thesis;
      :meth:`compute_proxy_returns_and_advantage`, once ``r_in`` is known).

    Both bootstrap time-limit truncations from the value of the terminal state / terminal observation,
    as SB3's PPO does: the algorithm passes ``γ·V(terminal)`` for truncated steps to :meth:`add`.
    Minibatches are sets of joint transitions (one copy at one step, every agent), so ``batch_size``
    counts joint transitions, like every step counter of this package.

    :param buffer_size: steps per env copy (``n_steps``)
    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param device: PyTorch device
    :param gae_lambda: λ of GAE (both estimates)
    :param gamma: discount factor
    :param n_envs: number of env copies
    :param n_agents: number of agents
    :param state_dim: size of the global state
    :param intrinsic_coef: λ of eq. 3.2, weight of the intrinsic reward in the proxy reward
    :param use_intrinsic: whether there is a proxy critic (MA3PO) or not (MAPPO)
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        gae_lambda: float = 1,
        gamma: float = 0.99,
        n_envs: int = 1,
        n_agents: int = 1,
        state_dim: int = 1,
        intrinsic_coef: float = 0.0,
        use_intrinsic: bool = True,
    ):
        self.n_agents = n_agents
        self.state_dim = state_dim
        self.intrinsic_coef = intrinsic_coef
        self.use_intrinsic = use_intrinsic
        super().__init__(buffer_size, observation_space, action_space, device, gae_lambda, gamma, n_envs)

    def reset(self) -> None:
        per_copy = (self.buffer_size, self.n_envs)
        per_agent = (*per_copy, self.n_agents)
        self.observations = np.zeros((*per_agent, *self.obs_shape), dtype=np.float32)
        self.actions = np.zeros((*per_agent, self.action_dim), dtype=np.float32)
        self.log_probs = np.zeros(per_agent, dtype=np.float32)
        self.states = np.zeros((*per_copy, self.state_dim), dtype=np.float32)
        self.rewards = np.zeros(per_copy, dtype=np.float32)  # team reward
        self.episode_starts = np.zeros(per_copy, dtype=np.float32)
        # centralised critic
        self.values = np.zeros(per_copy, dtype=np.float32)
        self.bootstrap = np.zeros(per_copy, dtype=np.float32)  # γ V(terminal state) at truncations
        self.advantages = np.zeros(per_copy, dtype=np.float32)
        self.returns = np.zeros(per_copy, dtype=np.float32)
        # proxy critics (MA3PO only)
        self.proxy_values = np.zeros(per_agent, dtype=np.float32)
        self.proxy_bootstrap = np.zeros(per_agent, dtype=np.float32)  # γ V^proxy(terminal obs) at truncations
        self.intrinsic_rewards = np.zeros(per_agent, dtype=np.float32)
        self.proxy_advantages = np.zeros(per_agent, dtype=np.float32)
        self.proxy_returns = np.zeros(per_agent, dtype=np.float32)
        self.last_values = np.zeros(self.n_envs, dtype=np.float32)
        self.last_proxy_values = np.zeros((self.n_envs, self.n_agents), dtype=np.float32)
        self.last_dones = np.zeros(self.n_envs, dtype=np.float32)
        self._flat: dict[str, th.Tensor] | None = None
        self.generator_ready = False
        self.pos = 0
        self.full = False

    def add(  # type: ignore[override]
        self,
        obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        episode_start: np.ndarray,
        log_prob: th.Tensor,
        state: np.ndarray,
        value: th.Tensor,
        bootstrap: np.ndarray,
        proxy_value: th.Tensor | None = None,
        proxy_bootstrap: np.ndarray | None = None,
    ) -> None:
        """Store one step of every copy.

        :param obs: ``(n_envs * n_agents, obs_dim)`` per-row observations
        :param action: ``(n_envs * n_agents, act_dim)`` sampled (unclipped) actions
        :param reward: ``(n_envs,)`` team rewards
        :param episode_start: ``(n_envs,)`` whether ``obs`` starts an episode
        :param log_prob: ``(n_envs, n_agents)`` log-probabilities of the actions
        :param state: ``(n_envs, state_dim)`` global states
        :param value: ``(n_envs,)`` centralised values of ``state``
        :param bootstrap: ``(n_envs,)`` ``γ V(terminal state)`` where the step hit a time limit, else 0
        :param proxy_value: ``(n_envs, n_agents)`` proxy values of ``obs``
        :param proxy_bootstrap: ``(n_envs, n_agents)`` ``γ V^proxy(terminal obs)`` at time limits, else 0
        """
        pos = self.pos
        self.observations[pos] = obs.reshape(self.n_envs, self.n_agents, *self.obs_shape)
        self.actions[pos] = action.reshape(self.n_envs, self.n_agents, self.action_dim)
        self.log_probs[pos] = log_prob.cpu().numpy()
        self.states[pos] = state
        self.rewards[pos] = reward
        self.episode_starts[pos] = episode_start
        self.values[pos] = value.cpu().numpy()
        self.bootstrap[pos] = bootstrap
        if proxy_value is not None:
            self.proxy_values[pos] = proxy_value.cpu().numpy()
            self.proxy_bootstrap[pos] = proxy_bootstrap
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    def _next_non_terminal(self, last_dones: np.ndarray) -> np.ndarray:
        return 1.0 - np.concatenate([self.episode_starts[1:], last_dones[None]], axis=0)

    def compute_returns_and_advantage(  # type: ignore[override]
        self, last_values: th.Tensor, dones: np.ndarray, last_proxy_values: th.Tensor | None = None
    ) -> None:
        """Extrinsic GAE and returns from the centralised critic; keeps what the proxy GAE needs later.

        :param last_values: ``(n_envs,)`` centralised values of the states after the last step
        :param dones: ``(n_envs,)`` whether the last step ended an episode
        :param last_proxy_values: ``(n_envs, n_agents)`` proxy values of the observations after the last step
        """
        self.last_values = last_values.cpu().numpy().astype(np.float32)
        self.last_dones = dones.astype(np.float32)
        if last_proxy_values is not None:
            self.last_proxy_values = last_proxy_values.cpu().numpy().astype(np.float32)
        self.advantages = generalized_advantages(
            self.rewards + self.bootstrap,
            self.values,
            self._next_non_terminal(self.last_dones),
            self.last_values,
            self.gamma,
            self.gae_lambda,
        )
        self.returns = self.advantages + self.values
        self._flat = None

    def compute_proxy_returns_and_advantage(self, intrinsic_rewards: np.ndarray) -> None:
        """Proxy GAE per agent on ``r^proxy = r + λ·r_in`` (eq. 3.2) from the proxy critics.

        :param intrinsic_rewards: ``(buffer_size, n_envs, n_agents)`` ``r_in = η(z, u)`` of the stored samples
        """
        self.intrinsic_rewards = intrinsic_rewards.astype(np.float32)
        proxy_rewards = self.rewards[..., None] + self.intrinsic_coef * self.intrinsic_rewards + self.proxy_bootstrap
        self.proxy_advantages = generalized_advantages(
            proxy_rewards,
            self.proxy_values,
            self._next_non_terminal(self.last_dones)[..., None],
            self.last_proxy_values,
            self.gamma,
            self.gae_lambda,
        )
        self.proxy_returns = self.proxy_advantages + self.proxy_values
        self._flat = None

    @property
    def actor_advantages(self) -> np.ndarray:
        """``(buffer_size, n_envs, n_agents)``: what the actor is trained on (proxy, or extrinsic for MAPPO)."""
        if self.use_intrinsic:
            return self.proxy_advantages
        return np.broadcast_to(self.advantages[..., None], self.log_probs.shape)

    def flat_tensors(self) -> dict[str, th.Tensor]:
        """Every field as a tensor over the ``N = buffer_size * n_envs`` joint transitions (cached)."""
        if self._flat is None:
            n = self.buffer_size * self.n_envs
            fields = {
                "observations": self.observations,
                "actions": self.actions,
                "old_log_prob": self.log_probs,
                "advantages": np.ascontiguousarray(self.actor_advantages),
                "states": self.states,
                "old_values": self.values,
                "returns": self.returns,
                "extrinsic_advantages": self.advantages,
                "old_proxy_values": self.proxy_values,
                "proxy_returns": self.proxy_returns,
            }
            self._flat = {name: self.to_torch(array.reshape(n, *array.shape[2:])) for name, array in fields.items()}
        return self._flat

    def get(self, batch_size: int | None = None) -> Generator[MultiAgentRolloutBufferSamples, None, None]:  # type: ignore[override]
        assert self.full, "The rollout buffer is not full"
        n = self.buffer_size * self.n_envs
        self.flat_tensors()
        indices = th.randperm(n, device=self.device)
        batch_size = n if batch_size is None else batch_size
        for start in range(0, n, batch_size):
            yield self._get_samples(indices[start : start + batch_size])

    def _get_samples(self, batch_inds: th.Tensor, env: VecNormalize | None = None) -> MultiAgentRolloutBufferSamples:  # type: ignore[override]
        flat = self.flat_tensors()
        empty = flat["old_proxy_values"][:0]
        return MultiAgentRolloutBufferSamples(
            observations=flat["observations"][batch_inds],
            actions=flat["actions"][batch_inds],
            old_log_prob=flat["old_log_prob"][batch_inds],
            advantages=flat["advantages"][batch_inds],
            states=flat["states"][batch_inds],
            old_values=flat["old_values"][batch_inds],
            returns=flat["returns"][batch_inds],
            old_proxy_values=flat["old_proxy_values"][batch_inds] if self.use_intrinsic else empty,
            proxy_returns=flat["proxy_returns"][batch_inds] if self.use_intrinsic else empty,
        )
