"""MAPPO's rollout buffer: per-agent observations and actions, the global state, the centralised critic's GAE."""

from __future__ import annotations

from collections.abc import Generator
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.vec_env import VecNormalize

from sb3_ma3po.mappo.type_aliases import MAPPORolloutBufferSamples


def discounted_cumsum(x: np.ndarray, coef: np.ndarray) -> np.ndarray:
    """``y_t = x_t + coef_t · y_{t+1}`` over the first axis (time), from ``y_T = 0`` backwards.

    The one sequential part of GAE (and of its adjoint): everything else is computed for all steps at once, so the
    loop over time holds one multiply-add.

    :param x: ``(T, ...)`` per-step terms
    :param coef: ``(T, ...)`` the factors (broadcastable to ``x``)
    """
    out = np.empty_like(x)
    running = np.zeros_like(x[0])
    for t in range(len(x) - 1, -1, -1):
        running = x[t] + coef[t] * running
        out[t] = running
    return out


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
    next_values = np.concatenate([values[1:], np.broadcast_to(last_values, values.shape[1:])[None]], axis=0)
    deltas = rewards + gamma * next_values * next_non_terminal - values  # the TD errors of every step
    return discounted_cumsum(deltas, gamma * gae_lambda * next_non_terminal)


class MAPPORolloutBuffer(RolloutBuffer):
    """Rollout buffer of MAPPO: ``buffer_size`` steps of ``n_envs`` env copies of ``n_agents`` agents.

    Per agent ``(T, n_envs, n_agents, ...)``: observations, actions, log-probabilities and the centralised
    critic's values, advantages and returns; per copy ``(T, n_envs, ...)``: the global state, the team
    reward, episode starts. The advantage is GAE from the centralised critic on the team reward
    (:meth:`compute_returns_and_advantage`); time-limit truncations are bootstrapped from the value of the
    terminal state, as SB3's PPO does (the algorithm passes ``γ·V(terminal)`` for truncated steps to
    :meth:`add`). Minibatches are sets of joint transitions (one copy at one step, every agent), so
    ``batch_size`` counts joint transitions, like every step counter of this package.

    :param buffer_size: steps per env copy (``n_steps``)
    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param device: PyTorch device
    :param gae_lambda: λ of GAE
    :param gamma: discount factor
    :param n_envs: number of env copies
    :param n_agents: number of agents
    :param state_dim: size of the global state
    """

    samples_class: ClassVar[Any] = MAPPORolloutBufferSamples  # a NamedTuple class, of the fields of _flat_arrays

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
    ):
        self.n_agents = n_agents
        self.state_dim = state_dim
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
        self.values = np.zeros(per_agent, dtype=np.float32)
        self.bootstrap = np.zeros(per_agent, dtype=np.float32)  # γ V(terminal state) at truncations
        self.advantages = np.zeros(per_agent, dtype=np.float32)
        self.returns = np.zeros(per_agent, dtype=np.float32)
        self.last_dones = np.zeros(self.n_envs, dtype=np.float32)
        self.last_values = np.zeros((self.n_envs, self.n_agents), dtype=np.float32)  # V after the last step
        self._fields_changed()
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
    ) -> None:
        """Store one step of every copy.

        :param obs: ``(n_envs, n_agents, obs_dim)`` observations
        :param action: ``(n_envs, n_agents, act_dim)`` sampled (unclipped) actions
        :param reward: ``(n_envs,)`` team rewards
        :param episode_start: ``(n_envs,)`` whether ``obs`` starts an episode
        :param log_prob: ``(n_envs, n_agents)`` log-probabilities of the actions
        :param state: ``(n_envs, state_dim)`` global states
        :param value: ``(n_envs, n_agents)`` centralised values
        :param bootstrap: ``(n_envs, n_agents)`` ``γ V(terminal state)`` where the step hit a time limit, else 0
        """
        pos = self.pos
        self.observations[pos] = obs
        self.actions[pos] = action
        self.log_probs[pos] = log_prob.cpu().numpy()
        self.states[pos] = state
        self.rewards[pos] = reward
        self.episode_starts[pos] = episode_start
        self.values[pos] = value.cpu().numpy()
        self.bootstrap[pos] = bootstrap
        self.pos += 1
        if self.pos == self.buffer_size:
            self.full = True

    def next_non_terminal(self) -> np.ndarray:
        """``(T, n_envs, 1)``: 0 where step ``t`` ended the copy's episode, else 1."""
        return 1.0 - np.concatenate([self.episode_starts[1:], self.last_dones[None]], axis=0)[..., None]

    def compute_returns_and_advantage(self, last_values: dict[str, th.Tensor], dones: np.ndarray) -> None:  # type: ignore[override]
        """The centralised critic's GAE and returns.

        :param last_values: the algorithm's rollout values of the step after the last (``"value"``:
            ``(n_envs, n_agents)``)
        :param dones: ``(n_envs,)`` whether the last step ended an episode
        """
        self.last_dones = dones.astype(np.float32)
        self.last_values = last_values["value"].cpu().numpy().astype(np.float32)
        self.advantages = self.extrinsic_advantages(self.gae_lambda)
        self.returns = self.advantages + self.values
        self._fields_changed()

    def extrinsic_advantages(self, gae_lambda: float) -> np.ndarray:
        """``(T, n_envs, n_agents)`` the centralised critic's GAE of the stored rollout at ``gae_lambda`` (the
        buffer's own λ gives :attr:`advantages`; 1 gives the discounted rewards to the rollout's end, bootstrapped
        there, less the values)."""
        return generalized_advantages(
            self.rewards[..., None] + self.bootstrap,
            self.values,
            self.next_non_terminal(),
            self.last_values,
            self.gamma,
            gae_lambda,
        )

    def _flat_arrays(self) -> dict[str, np.ndarray]:
        """The arrays of :attr:`samples_class`'s fields, ``(T, n_envs, ...)``."""
        return {
            "observations": self.observations,
            "actions": self.actions,
            "old_log_prob": self.log_probs,
            "states": self.states,
            "advantages": self.advantages,
            "old_values": self.values,
            "returns": self.returns,
        }

    def _fields_changed(self) -> None:
        """Drop the tensors made from the sample fields (call after any of :meth:`_flat_arrays` changes)."""
        self._packed: th.Tensor | None = None
        self._flat: dict[str, th.Tensor] | None = None

    def _packed_fields(self) -> th.Tensor:
        """Every sample field side by side in one ``(N, features)`` tensor over the ``N = buffer_size * n_envs``
        joint transitions (cached), so a minibatch is one gather (:meth:`samples`)."""
        if self._packed is None:
            n = self.buffer_size * self.n_envs
            arrays = {name: a.reshape(n, *a.shape[2:]) for name, a in self._flat_arrays().items()}
            widths = [int(np.prod(a.shape[1:], dtype=np.int64)) for a in arrays.values()]
            self._packed = self.to_torch(np.concatenate([a.reshape(n, -1) for a in arrays.values()], axis=1))
            self._layout = [(name, a.shape[1:], width) for (name, a), width in zip(arrays.items(), widths)]
        return self._packed

    def flat_tensors(self) -> dict[str, th.Tensor]:
        """Every sample field as a tensor over the ``N`` joint transitions (cached; MA3PO's meta step reads them).

        They are contiguous copies, not column views of :meth:`_packed_fields`: on a ``(N, n_agents, ·)`` column view
        PyTorch's forward-mode products (the meta-gradient's Jacobian-vector products over the rollout) expand the
        weights to one copy per sample, which took most of MA3PO's meta step. The minibatches do not need them.
        """
        if self._flat is None:
            self._flat = {name: field.contiguous() for name, field in self._unpack(self._packed_fields()).items()}
        return self._flat

    def _unpack(self, packed: th.Tensor) -> dict[str, th.Tensor]:
        """Views of the fields in rows of the packed tensor."""
        fields, start = {}, 0
        for name, shape, width in self._layout:
            fields[name] = packed[:, start : start + width].reshape(packed.shape[0], *shape)
            start += width
        return fields

    def minibatch_indices(self, batch_size: int | None = None) -> Generator[th.Tensor, None, None]:
        """The joint transitions of each minibatch of ``batch_size``, in a random order (one batch if ``None``)."""
        assert self.full, "The rollout buffer is not full"
        n = self.buffer_size * self.n_envs
        indices = th.randperm(n, device=self.device)
        batch_size = n if batch_size is None else batch_size
        for start in range(0, n, batch_size):
            yield indices[start : start + batch_size]

    def get(self, batch_size: int | None = None) -> Generator[Any, None, None]:
        """Minibatches of ``batch_size`` joint transitions, in a random order (all of them if ``None``)."""
        for indices in self.minibatch_indices(batch_size):
            yield self.samples(indices)

    def samples(self, indices: th.Tensor, **replace: th.Tensor) -> Any:
        """The samples of the joint transitions ``indices``: one gather for every field. ``replace`` gives fields
        computed elsewhere over the whole rollout (``(N, ...)``; a replay of the phase substitutes advantages)."""
        fields = self._unpack(self._packed_fields()[indices])
        fields.update({name: value[indices] for name, value in replace.items()})
        return self.samples_class(*(fields[name] for name in self.samples_class._fields))

    def _get_samples(self, batch_inds: th.Tensor, env: VecNormalize | None = None) -> Any:  # type: ignore[override]
        return self.samples(batch_inds)
