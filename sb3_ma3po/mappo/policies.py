"""MAPPO's policy: decentralised Gaussian actors and a centralised critic on the global state."""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_ma3po.common.policies import MultiAgentPolicy
from sb3_ma3po.common.torch_layers import AgentMLP, mlp

LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


class GaussianActor(nn.Module):
    """Decentralised diagonal-Gaussian actors ``π_θ(u | z)``, padded action dimensions masked out.

    ``forward(obs, actions)`` is the log-probability, so the meta-gradient of MA3PO can take
    Jacobian-vector products of it with ``torch.func``.

    :param mean_net: per-agent MLP ``z → mean`` (``(..., n_agents, obs_dim) → (..., n_agents, act_dim)``)
    :param action_mask: ``(n_agents, act_dim)`` 1 on each agent's own action dimensions, 0 on padding
    :param share_parameters: one log-std for all agents or one per agent
    :param log_std_init: initial log standard deviation
    """

    def __init__(self, mean_net: AgentMLP, action_mask: np.ndarray, share_parameters: bool, log_std_init: float = 0.0):
        super().__init__()
        self.mean_net = mean_net
        n_agents, act_dim = action_mask.shape
        std_shape = (act_dim,) if share_parameters else (n_agents, act_dim)
        self.log_std = nn.Parameter(th.full(std_shape, float(log_std_init)))
        self.register_buffer("action_mask", th.as_tensor(action_mask, dtype=th.float32))

    def distribution(self, obs: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """Mean ``(..., n_agents, act_dim)`` and log-std (broadcastable to it)."""
        return self.mean_net(obs), self.log_std.expand(self.action_mask.shape)

    def log_prob_of(self, mean: th.Tensor, log_std: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``(..., n_agents)``: sum over the agent's own action dimensions of the Gaussian log-density."""
        z = (actions - mean) * th.exp(-log_std)
        return ((-0.5 * z.square() - log_std - LOG_SQRT_2PI) * self.action_mask).sum(-1)

    def entropy(self) -> th.Tensor:
        """``(n_agents,)``: entropy of each agent's Gaussian over its own action dimensions."""
        log_std = self.log_std.expand(self.action_mask.shape)
        return ((0.5 + LOG_SQRT_2PI + log_std) * self.action_mask).sum(-1)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        mean, log_std = self.distribution(obs)
        return self.log_prob_of(mean, log_std, actions)

    def sample(self, obs: th.Tensor, deterministic: bool = False) -> tuple[th.Tensor, th.Tensor]:
        """Actions ``(..., n_agents, act_dim)`` and their log-probabilities ``(..., n_agents)``."""
        mean, log_std = self.distribution(obs)
        if deterministic:
            return mean, self.log_prob_of(mean, log_std, mean)
        noise = th.randn_like(mean)
        actions = mean + th.exp(log_std) * noise
        log_prob = ((-0.5 * noise.square() - log_std - LOG_SQRT_2PI) * self.action_mask).sum(-1)
        return actions, log_prob


class MAPPOPolicy(MultiAgentPolicy):
    """Actors ``π_θ(u|z)`` and the centralised critic ``V_ϕ(s)`` in one module, trained by ``optimizer`` (α).

    The centralised critic is one network per team whatever ``share_parameters`` says: its input and target
    are the same for every agent; :meth:`predict_values` repeats its value for every agent.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param lr_schedule: learning rate schedule of ``optimizer`` (α)
    :param net_arch: hidden sizes, a ``list`` for every network or a ``dict`` keyed by :attr:`networks`
        (``pi``, ``vf``); default one hidden layer of 64 units (the thesis, Section 5.0.2)
    :param log_std_init: initial log standard deviation of the actions
    :param optimizer_class: optimizer of actors and critic
    :param optimizer_kwargs: its keyword arguments (default ``eps=1e-5`` for Adam, as SB3's PPO, fused kernel)
    :param kwargs: :class:`~sb3_ma3po.common.policies.MultiAgentPolicy`'s team arguments: ``n_agents``,
        ``state_dim``, ``action_mask``, ``share_parameters`` (one actor for all agents with an agent one-hot, or
        one each), ``activation_fn`` (default ``nn.ReLU``, the thesis)
    """

    # the networks ``net_arch`` sizes
    networks: ClassVar[tuple[str, ...]] = ("pi", "vf")

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        log_std_init: float = 0.0,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        if optimizer_kwargs is None:
            # SB3 PPO's eps; the fused kernel is ~3x faster than the per-tensor loop on CPU for small nets
            optimizer_kwargs = {"eps": 1e-5, "fused": True} if optimizer_class == th.optim.Adam else {}
        super().__init__(
            observation_space,
            action_space,
            net_arch=net_arch,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            **kwargs,
        )
        self.log_std_init = log_std_init
        if isinstance(net_arch, dict):
            unknown = set(net_arch) - set(self.networks)
            if unknown:
                raise ValueError(f"net_arch has no network {sorted(unknown)}; its keys are {list(self.networks)}.")
            self.hidden_sizes = {name: list(net_arch.get(name, [64])) for name in self.networks}
        else:
            self.hidden_sizes = dict.fromkeys(self.networks, [64] if net_arch is None else list(net_arch))
        self._build_networks()
        self._build_optimizers(lr_schedule)

    def _build_networks(self) -> None:
        hidden = self.hidden_sizes
        self.actor = GaussianActor(
            self.agent_mlp(self.obs_dim, self.act_dim, hidden["pi"], output_gain=0.01),
            self.action_mask_array,
            self.share_parameters,
            self.log_std_init,
        )
        self.centralized_critic = mlp(self.state_dim, 1, hidden["vf"], self.activation_fn, output_gain=1.0)

    def policy_phase_parameters(self) -> list[nn.Parameter]:
        """What ``optimizer`` trains and the policy phase clips: the actors and the critic(s)."""
        return [*self.actor.parameters(), *self.centralized_critic.parameters()]

    def _build_optimizers(self, lr_schedule: Schedule) -> None:
        self.optimizer = self.optimizer_class(self.policy_phase_parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(log_std_init=self.log_std_init)
        return data

    def predict_values(self, states: th.Tensor) -> th.Tensor:
        """Centralised values ``V(s)`` for states ``(..., state_dim)``, one per agent: ``(..., n_agents)``."""
        return self.centralized_critic(states).expand(*states.shape[:-1], self.n_agents)

    def team_actions(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self.actor.sample(obs, deterministic=deterministic)[0]


MlpPolicy = MAPPOPolicy
