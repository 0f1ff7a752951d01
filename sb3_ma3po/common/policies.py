"""The base of every multi-agent policy of the package: the team's sizes and VecEnv-row handling."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from torch import nn

from sb3_ma3po.common.torch_layers import AgentMLP
from sb3_ma3po.common.utils import check_bool
from sb3_ma3po.common.vec_env.indexing import copies_to_rows, rows_to_copies


def constant_zero(_: float) -> float:
    """A placeholder learning-rate schedule (picklable): saved models restore their optimizers' state separately."""
    return 0.0


class MultiAgentPolicy(BasePolicy):
    """A policy for a team: decentralised per-agent networks on ``(..., n_agents, features)`` tensors.

    ``predict`` takes VecEnv rows (row ``i`` = copy ``i // n_agents``, agent ``i % n_agents``); subclasses
    implement :meth:`team_actions` on ``(n_envs, n_agents, obs_dim)`` observations.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param n_agents: number of agents
    :param state_dim: size of the global state
    :param action_mask: ``(n_agents, act_dim)`` bool, ``False`` on padded action dimensions (default all own)
    :param share_parameters: one network of each kind for all agents (with an agent one-hot) or one per agent
    :param net_arch: hidden layer sizes
    :param activation_fn: activation after each hidden layer
    :param optimizer_class: optimizer class
    :param optimizer_kwargs: its keyword arguments
    :param squash_output: whether actions live in ``[-1, 1]`` (``predict`` rescales them to the bounds)
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        n_agents: int = 1,
        state_dim: int = 1,
        action_mask: np.ndarray | None = None,
        share_parameters: bool = True,
        net_arch: Any = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        squash_output: bool = False,
    ):
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=False,
            squash_output=squash_output,
        )
        self.obs_dim, self.act_dim = int(observation_space.shape[0]), int(action_space.shape[0])
        self.n_agents, self.state_dim = n_agents, state_dim
        self.action_mask_array = (
            np.ones((n_agents, self.act_dim), bool) if action_mask is None else np.asarray(action_mask, bool)
        )
        self.share_parameters = check_bool("share_parameters", share_parameters)
        self.net_arch = net_arch
        self.activation_fn = activation_fn

    def agent_mlp(
        self,
        in_features: int,
        out_features: int,
        hidden: list[int],
        output_gain: float = 1.0,
        ortho_init: bool = True,
        input_layer_norm: bool = False,
    ) -> AgentMLP:
        """A per-agent MLP of this team (shared with an agent id, or one per agent)."""
        return AgentMLP(
            in_features, out_features, hidden, self.activation_fn, self.n_agents, self.share_parameters, output_gain,
            ortho_init, input_layer_norm,
        )  # fmt: skip

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.pop("normalize_images", None)  # always False here, not a constructor argument (policy.save / Policy.load)
        data.update(
            n_agents=self.n_agents,
            state_dim=self.state_dim,
            action_mask=self.action_mask_array,
            share_parameters=self.share_parameters,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            lr_schedule=constant_zero,  # placeholder: the optimizers' state is restored separately
        )
        return data

    def team_actions(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        """``(..., n_agents, act_dim)`` actions for ``(..., n_agents, obs_dim)`` observations."""
        raise NotImplementedError

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict`` on VecEnv rows, whose shape is checked first: SB3's message ('please use (16,) or
        (n_env, 16)') offers a single row, which is not a team."""
        shape = np.shape(observation) if not isinstance(observation, dict) else None
        if shape is not None and (len(shape) != 2 or shape[1] != self.obs_dim or shape[0] % self.n_agents):
            n = self.n_agents
            raise ValueError(
                f"observation: expected VecEnv rows of shape (n_envs * {n}, {self.obs_dim}) (row i = env copy i // {n}, "
                f"agent i % {n}; every agent's observation padded to {self.obs_dim}), or, for the model's predict, a "
                f"dict {{agent: observation}} of one env; got shape {shape}."
            )
        return super().predict(observation, state, episode_start, deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        obs = rows_to_copies(observation.float(), self.n_agents)  # type: ignore[union-attr]
        return copies_to_rows(self.team_actions(obs, deterministic))

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic)
