"""Policies of the off-policy baselines: deterministic actors with centralised / factored critics, CEM Q-agents.

Actions live in ``[-1, 1]`` inside the networks and the replay buffer (``squash_output``: ``predict``
rescales them to the action bounds). Per-agent networks are :class:`~sb3_ma3po.common.policies.AgentMLP`
(shared with an agent id, or stacked per agent); padded action dimensions are zeroed before any critic
or Q-network sees them.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_ma3po.common.cem import cem_argmax, cem_noise
from sb3_ma3po.common.mixers import QMixer, VDNMixer
from sb3_ma3po.common.policies import AgentMLP, constant_zero, mlp


def _frozen_copy(module: nn.Module) -> nn.Module:
    target = copy.deepcopy(module)
    target.requires_grad_(False)
    return target


class _TeamPolicy(BasePolicy):
    """Common constructor arguments and VecEnv-row handling."""

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        n_agents: int,
        state_dim: int,
        action_mask: np.ndarray | None,
        share_parameters: bool,
        net_arch: list[int] | None,
        activation_fn: type[nn.Module],
        optimizer_class: type[th.optim.Optimizer],
        optimizer_kwargs: dict[str, Any] | None,
    ):
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=False,
            squash_output=True,
        )
        self.obs_dim, self.act_dim = int(observation_space.shape[0]), int(action_space.shape[0])
        self.n_agents, self.state_dim = n_agents, state_dim
        self.action_mask_array = (
            np.ones((n_agents, self.act_dim), bool) if action_mask is None else np.asarray(action_mask, bool)
        )
        self.register_buffer("action_mask", th.as_tensor(self.action_mask_array, dtype=th.float32))
        self.share_parameters = share_parameters
        self.net_arch = [64, 64] if net_arch is None else list(net_arch)
        self.activation_fn = activation_fn

    def _agent_net(self, in_features: int, out_features: int) -> AgentMLP:
        return AgentMLP(in_features, out_features, self.net_arch, self.activation_fn, self.n_agents, self.share_parameters)

    def _constructor_data(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            n_agents=self.n_agents,
            state_dim=self.state_dim,
            action_mask=self.action_mask_array,
            share_parameters=self.share_parameters,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    def greedy_scaled_actions(self, obs: th.Tensor) -> th.Tensor:
        """``(..., n_agents, act_dim)`` greedy actions in ``[-1, 1]`` for ``(..., n_agents, obs_dim)`` observations."""
        raise NotImplementedError

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        obs = observation.float()  # type: ignore[union-attr]
        if obs.shape[0] % self.n_agents:
            raise ValueError(
                f"predict needs the observations of all {self.n_agents} agents of each env copy, in the VecEnv's row "
                f"order, or a dict {{agent: observation}}; got {obs.shape[0]} rows."
            )
        actions = self.greedy_scaled_actions(obs.reshape(-1, self.n_agents, self.obs_dim))
        return actions.reshape(-1, self.act_dim)


class CentralizedCritic(nn.Module):
    """MADDPG's ``Q(s, u_1..u_n)``: one MLP on the global state and every agent's (unpadded) action."""

    def __init__(self, state_dim: int, n_agents: int, act_dim: int, net_arch: list[int], activation_fn: type[nn.Module]):
        super().__init__()
        self.net = mlp(state_dim + n_agents * act_dim, 1, net_arch, activation_fn, output_gain=1.0)

    def forward(self, obs: th.Tensor, actions: th.Tensor, states: th.Tensor) -> th.Tensor:
        return self.net(th.cat([states, actions.flatten(-2)], dim=-1)).squeeze(-1)


class FactoredCritic(nn.Module):
    """FacMADDPG's critic: a monotonic QMIX mixing, on the state, of per-agent ``Q^a(z^a, u^a)``."""

    def __init__(self, utilities: AgentMLP, mixer: nn.Module):
        super().__init__()
        self.utilities, self.mixer = utilities, mixer

    def forward(self, obs: th.Tensor, actions: th.Tensor, states: th.Tensor) -> th.Tensor:
        agent_qs = self.utilities(th.cat([obs, actions], dim=-1)).squeeze(-1)
        return self.mixer(agent_qs, states)


class MADDPGPolicy(_TeamPolicy):
    """Deterministic decentralised actors ``μ^a(z^a)`` (``tanh``) and a centralised critic, with targets.

    :param critic: ``"centralized"`` (MADDPG: ``Q(s, u_1..u_n)``) or ``"factored"`` (FacMADDPG: QMIX mixing of
        ``Q^a(z^a, u^a)`` on ``s``)
    :param mixer_kwargs: :class:`~sb3_ma3po.common.mixers.QMixer` arguments of the factored critic
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        n_agents: int = 1,
        state_dim: int = 1,
        action_mask: np.ndarray | None = None,
        share_parameters: bool = True,
        critic: str = "centralized",
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        mixer_kwargs: dict[str, Any] | None = None,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        super().__init__(
            observation_space, action_space, n_agents, state_dim, action_mask, share_parameters, net_arch, activation_fn,
            optimizer_class, optimizer_kwargs,
        )  # fmt: skip
        if critic not in ("centralized", "factored"):
            raise ValueError(f"critic must be 'centralized' or 'factored', got {critic!r}.")
        self.critic_kind, self.mixer_kwargs = critic, dict(mixer_kwargs or {})
        self.actor = nn.Sequential(self._agent_net(self.obs_dim, self.act_dim), nn.Tanh())
        if critic == "centralized":
            self.critic: nn.Module = CentralizedCritic(state_dim, n_agents, self.act_dim, self.net_arch, activation_fn)
        else:
            self.critic = FactoredCritic(
                self._agent_net(self.obs_dim + self.act_dim, 1), QMixer(n_agents, state_dim, **self.mixer_kwargs)
            )
        self.actor_target, self.critic_target = _frozen_copy(self.actor), _frozen_copy(self.critic)
        self.actor.optimizer = optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[assignment]
        self.critic.optimizer = optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[assignment]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {
            **self._constructor_data(),
            "critic": self.critic_kind,
            "mixer_kwargs": self.mixer_kwargs,
            "lr_schedule": constant_zero,
        }

    def q_value(self, obs: th.Tensor, actions: th.Tensor, states: th.Tensor, target: bool = False) -> th.Tensor:
        """``Q`` of joint actions (``[-1, 1]``, padded dimensions zeroed here): ``(...,)``."""
        critic = self.critic_target if target else self.critic
        return critic(obs, actions * self.action_mask, states)

    def greedy_scaled_actions(self, obs: th.Tensor, target: bool = False) -> th.Tensor:
        return (self.actor_target if target else self.actor)(obs)


class CEMQPolicy(_TeamPolicy):
    """Per-agent ``Q^a(z^a, u^a)`` with a mixer (``"vdn"``: COVDN, ``"qmix"``: COMIX); greedy actions by CEM.

    Because both mixers are monotonic in every ``Q^a``, each agent maximising its own ``Q^a`` maximises
    ``Q_tot``: the CEM runs per agent, decentralised.

    :param mixer: ``"vdn"`` or ``"qmix"``
    :param mixer_kwargs: :class:`~sb3_ma3po.common.mixers.QMixer` arguments
    :param cem_samples: candidates per CEM iteration (FACMAC: 64)
    :param cem_elites: elites kept per iteration (FACMAC: 6)
    :param cem_iterations: CEM iterations (FACMAC: 2)
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        n_agents: int = 1,
        state_dim: int = 1,
        action_mask: np.ndarray | None = None,
        share_parameters: bool = True,
        mixer: str = "vdn",
        net_arch: list[int] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        mixer_kwargs: dict[str, Any] | None = None,
        cem_samples: int = 64,
        cem_elites: int = 6,
        cem_iterations: int = 2,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        super().__init__(
            observation_space, action_space, n_agents, state_dim, action_mask, share_parameters, net_arch, activation_fn,
            optimizer_class, optimizer_kwargs,
        )  # fmt: skip
        if mixer not in ("vdn", "qmix"):
            raise ValueError(f"mixer must be 'vdn' or 'qmix', got {mixer!r}.")
        self.mixer_kind, self.mixer_kwargs = mixer, dict(mixer_kwargs or {})
        self.cem = {"n_samples": cem_samples, "n_elites": cem_elites, "n_iterations": cem_iterations}
        # fixed CEM draws (saved with the model): greedy actions are a function of the observation alone
        self.register_buffer("cem_noise", cem_noise(cem_iterations, cem_samples, self.act_dim))
        self.q_net = self._agent_net(self.obs_dim + self.act_dim, 1)
        self.mixer: nn.Module = VDNMixer() if mixer == "vdn" else QMixer(n_agents, state_dim, **self.mixer_kwargs)
        self.q_net_target, self.mixer_target = _frozen_copy(self.q_net), _frozen_copy(self.mixer)
        self.optimizer = optimizer_class(
            [*self.q_net.parameters(), *self.mixer.parameters()], lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {
            **self._constructor_data(),
            "mixer": self.mixer_kind,
            "mixer_kwargs": self.mixer_kwargs,
            "cem_samples": self.cem["n_samples"],
            "cem_elites": self.cem["n_elites"],
            "cem_iterations": self.cem["n_iterations"],
            "lr_schedule": constant_zero,
        }

    def agent_q(self, obs: th.Tensor, actions: th.Tensor, target: bool = False) -> th.Tensor:
        """``Q^a(z^a, u^a)`` of every agent, ``(..., n_agents)``."""
        q_net = self.q_net_target if target else self.q_net
        return q_net(th.cat([obs, actions * self.action_mask], dim=-1)).squeeze(-1)

    def q_total(self, obs: th.Tensor, actions: th.Tensor, states: th.Tensor, target: bool = False) -> th.Tensor:
        mixer = self.mixer_target if target else self.mixer
        return mixer(self.agent_q(obs, actions, target), states)

    def greedy_scaled_actions(self, obs: th.Tensor, target: bool = False) -> th.Tensor:
        expanded = obs.unsqueeze(0)
        with th.no_grad():
            return cem_argmax(
                lambda candidates: self.agent_q(expanded.expand(candidates.shape[0], *obs.shape), candidates, target),
                (*obs.shape[:-1], self.act_dim),
                self.cem_noise,
                n_elites=self.cem["n_elites"],
            )
