"""MADDPG's and FacMADDPG's policy: deterministic decentralised actors with a centralised or a factored critic."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_ma3po.common.off_policy.policies import OffPolicyTeamPolicy, frozen_copy
from sb3_ma3po.common.torch_layers import AgentMLP, mlp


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


class MADDPGPolicy(OffPolicyTeamPolicy):
    """Deterministic decentralised actors ``μ^a(z^a)`` (``tanh``) and a centralised critic, with targets.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param lr_schedule: learning rate schedule of both optimizers
    :param critic: ``"centralized"`` (MADDPG: ``Q(s, u_1..u_n)``) or ``"factored"`` (FacMADDPG: QMIX mixing of
        ``Q^a(z^a, u^a)`` on ``s``)
    :param kwargs: :class:`~sb3_ma3po.common.off_policy.policies.OffPolicyTeamPolicy`'s arguments: the team's
        sizes, ``net_arch`` of actors and critic (default ``[64, 64]``), ``share_parameters`` (actors and the
        factored critic's utilities), ``mixer_kwargs`` (its mixer), ``activation_fn``, ``optimizer_class`` and
        ``optimizer_kwargs`` (both optimizers)
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        critic: str = "centralized",
        **kwargs: Any,
    ):
        super().__init__(observation_space, action_space, **kwargs)
        n_agents, state_dim, optimizer_class = self.n_agents, self.state_dim, self.optimizer_class
        if critic not in ("centralized", "factored"):
            raise ValueError(f"critic must be 'centralized' or 'factored', got {critic!r}.")
        if critic == "centralized" and self.mixer_kwargs:  # they were ignored
            raise ValueError(
                "mixer_kwargs: MADDPG's centralised critic has no mixer (FacMADDPG's factored critic has), "
                f"got {self.mixer_kwargs!r}."
            )
        self.critic_kind = critic
        self.actor = nn.Sequential(self.agent_mlp(self.obs_dim, self.act_dim, self.net_arch), nn.Tanh())
        if critic == "centralized":
            self.critic: nn.Module = CentralizedCritic(state_dim, n_agents, self.act_dim, self.net_arch, self.activation_fn)
        else:
            self.critic = FactoredCritic(self.agent_mlp(self.obs_dim + self.act_dim, 1, self.net_arch), self.qmix_mixer())
        self.actor_target, self.critic_target = frozen_copy(self.actor), frozen_copy(self.critic)
        # torch types a module's attributes as Tensor | Module, and its Optimizer base takes no lr (Adam etc. do)
        self.actor.optimizer = optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[assignment,call-arg]
        self.critic.optimizer = optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[assignment,call-arg]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "critic": self.critic_kind}

    def q_total(self, obs: th.Tensor, actions: th.Tensor, states: th.Tensor, target: bool = False) -> th.Tensor:
        critic = self.critic_target if target else self.critic
        return critic(obs, actions * self.action_mask, states)

    def greedy_scaled_actions(self, obs: th.Tensor, target: bool = False) -> th.Tensor:
        return (self.actor_target if target else self.actor)(obs)


MlpPolicy = MADDPGPolicy
