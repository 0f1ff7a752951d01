"""The MA3PO policy: Gaussian actors, a centralised critic, proxy critics and the intrinsic-reward head.

Every per-agent network works on tensors shaped ``(..., n_agents, features)``. With parameter sharing
one network serves all agents, told apart by the agent one-hot (implemented as a learned per-agent bias
of the first layer, which is exactly a linear layer on ``[z, onehot(a)]``); without it each agent has
its own weights, stored stacked ``(n_agents, in, out)`` and applied in one batched product — no Python
loop over agents.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

LOG_SQRT_2PI = 0.5 * math.log(2 * math.pi)


def constant_zero(_: float) -> float:
    """A placeholder learning-rate schedule (picklable)."""
    return 0.0


class AgentLinear(nn.Module):
    """A linear layer for every agent of ``(..., n_agents, in_features)`` inputs.

    :param in_features: input size
    :param out_features: output size
    :param n_agents: number of agents
    :param share_parameters: one weight matrix for all agents (plus a per-agent bias if ``agent_bias``)
        or one per agent
    :param agent_bias: add the agent one-hot's weights (shared weights only; the first layer)
    """

    def __init__(self, in_features: int, out_features: int, n_agents: int, share_parameters: bool, agent_bias: bool = False):
        super().__init__()
        self.share_parameters = share_parameters
        if share_parameters:
            self.weight = nn.Parameter(th.empty(out_features, in_features))
            self.bias = nn.Parameter(th.zeros(out_features))
            self.agent_bias = nn.Parameter(th.zeros(n_agents, out_features)) if agent_bias else None
        else:
            self.weight = nn.Parameter(th.empty(n_agents, in_features, out_features))
            self.bias = nn.Parameter(th.zeros(n_agents, out_features))
            self.agent_bias = None
        self.reset_parameters(gain=math.sqrt(2))

    def reset_parameters(self, gain: float) -> None:
        """Orthogonal weights with ``gain`` (per agent when unshared), zero biases."""
        with th.no_grad():
            if self.share_parameters:
                nn.init.orthogonal_(self.weight, gain=gain)
            else:
                for weight in self.weight:
                    nn.init.orthogonal_(weight, gain=gain)
            self.bias.zero_()
            if self.agent_bias is not None:
                self.agent_bias.zero_()

    def forward(self, x: th.Tensor) -> th.Tensor:
        if self.share_parameters:
            out = nn.functional.linear(x, self.weight, self.bias)
            return out if self.agent_bias is None else out + self.agent_bias
        return th.einsum("...ai,aio->...ao", x, self.weight) + self.bias


class AgentMLP(nn.Module):
    """An MLP for every agent of ``(..., n_agents, in_features)`` inputs, shared (with agent id) or per agent.

    :param in_features: input size
    :param out_features: output size
    :param hidden: hidden layer sizes
    :param activation_fn: activation after each hidden layer
    :param n_agents: number of agents
    :param share_parameters: see :class:`AgentLinear`
    :param output_gain: orthogonal-init gain of the output layer
    """

    def __init__(
        self,
        in_features: int,
        out_features: int,
        hidden: Sequence[int],
        activation_fn: type[nn.Module],
        n_agents: int,
        share_parameters: bool,
        output_gain: float = 1.0,
    ):
        super().__init__()
        sizes = [in_features, *hidden, out_features]
        layers: list[nn.Module] = []
        for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
            layers.append(AgentLinear(n_in, n_out, n_agents, share_parameters, agent_bias=share_parameters and i == 0))
            if i < len(sizes) - 2:
                layers.append(activation_fn())
        layers[-1].reset_parameters(gain=output_gain)
        self.net = nn.Sequential(*layers)

    def forward(self, x: th.Tensor) -> th.Tensor:
        return self.net(x)


def mlp(
    in_features: int, out_features: int, hidden: Sequence[int], activation_fn: type[nn.Module], output_gain: float
) -> nn.Sequential:
    """A plain MLP with orthogonal init (the centralised critic: one per team)."""
    sizes = [in_features, *hidden, out_features]
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(itertools.pairwise(sizes)):
        linear = nn.Linear(n_in, n_out)
        nn.init.orthogonal_(linear.weight, gain=output_gain if i == len(sizes) - 2 else math.sqrt(2))
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if i < len(sizes) - 2:
            layers.append(activation_fn())
    return nn.Sequential(*layers)


class GaussianActor(nn.Module):
    """Decentralised diagonal-Gaussian actors ``π_θ(u | z)``, padded action dimensions masked out.

    ``forward(obs, actions)`` is the log-probability, so the meta-gradient can take Jacobian-vector
    products of it with ``torch.func`` (:mod:`sb3_ma3po.common.meta_gradient`).

    :param obs_dim: (padded) observation size
    :param act_dim: (padded) action size
    :param hidden: hidden layer sizes
    :param activation_fn: activation
    :param n_agents: number of agents
    :param share_parameters: one network for all agents (with agent id) or one per agent
    :param action_mask: ``(n_agents, act_dim)`` 1 on each agent's own action dimensions, 0 on padding
    :param log_std_init: initial log standard deviation
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int],
        activation_fn: type[nn.Module],
        n_agents: int,
        share_parameters: bool,
        action_mask: np.ndarray,
        log_std_init: float = 0.0,
    ):
        super().__init__()
        self.mean_net = AgentMLP(obs_dim, act_dim, hidden, activation_fn, n_agents, share_parameters, output_gain=0.01)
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


class IntrinsicReward(nn.Module):
    """The intrinsic-reward head ``r_in = η(z, u)``, bounded as ``bound · tanh(x / bound)`` (as LIIR does).

    Padded action dimensions are zeroed before they enter, so they cannot change ``r_in``.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden: Sequence[int],
        activation_fn: type[nn.Module],
        n_agents: int,
        share_parameters: bool,
        action_mask: np.ndarray,
        bound: float,
    ):
        super().__init__()
        self.bound = float(bound)
        self.net = AgentMLP(obs_dim + act_dim, 1, hidden, activation_fn, n_agents, share_parameters, output_gain=1.0)
        self.register_buffer("action_mask", th.as_tensor(action_mask, dtype=th.float32))

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        x = self.net(th.cat([obs, actions * self.action_mask], dim=-1)).squeeze(-1)
        return self.bound * th.tanh(x / self.bound)


class MA3POPolicy(BasePolicy):
    """Actors, centralised critic ``V_ϕ(s)``, proxy critics ``V^proxy_φ(z)`` and ``η(z, u)`` in one module.

    ``optimizer`` (learning rate α) trains the actor and both critics; ``intrinsic_optimizer`` (β) trains
    ``η`` only. The centralised critic is one network per team whatever ``share_parameters`` says: its
    input and target are the same for every agent.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param lr_schedule: learning rate schedule of ``optimizer`` (α)
    :param n_agents: number of agents
    :param state_dim: size of the global state
    :param action_mask: ``(n_agents, act_dim)`` bool, ``False`` on padded action dimensions
    :param share_parameters: one actor / proxy critic / ``η`` for all agents (agent one-hot input) or one each
    :param use_intrinsic: build ``η`` and the proxy critics (MA3PO) or not (MAPPO)
    :param intrinsic_lr_schedule: learning rate schedule of ``intrinsic_optimizer`` (β)
    :param net_arch: hidden sizes, ``list`` for all networks or ``dict(pi=..., vf=..., intrinsic=...)``;
        default one hidden layer of 64 units (the thesis, Section 5.0.2)
    :param activation_fn: activation (default ``nn.ReLU``, the thesis)
    :param ortho_init: orthogonal initialisation (always on; kept for SB3 compatibility)
    :param log_std_init: initial log standard deviation of the actions
    :param intrinsic_reward_bound: ``|r_in| < bound``
    :param optimizer_class: optimizer of actor and critics
    :param optimizer_kwargs: its keyword arguments (default ``eps=1e-5`` for Adam, as SB3's PPO)
    :param intrinsic_optimizer_class: optimizer of ``η``
    :param intrinsic_optimizer_kwargs: its keyword arguments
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
        use_intrinsic: bool = True,
        intrinsic_lr_schedule: Schedule | None = None,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        ortho_init: bool = True,
        log_std_init: float = 0.0,
        intrinsic_reward_bound: float = 10.0,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
        intrinsic_optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        intrinsic_optimizer_kwargs: dict[str, Any] | None = None,
    ):
        if optimizer_kwargs is None:
            # SB3 PPO's eps; the fused kernel is ~3x faster than the per-tensor loop on CPU for small nets
            optimizer_kwargs = {"eps": 1e-5, "fused": True} if optimizer_class == th.optim.Adam else {}
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=False,
        )
        obs_dim, act_dim = int(observation_space.shape[0]), int(action_space.shape[0])
        if action_mask is None:
            action_mask = np.ones((n_agents, act_dim), dtype=bool)
        if isinstance(net_arch, dict):
            arch = {"pi": [64], "vf": [64], "intrinsic": [64], **net_arch}
        else:
            hidden = [64] if net_arch is None else list(net_arch)
            arch = {"pi": hidden, "vf": hidden, "intrinsic": hidden}
        self.n_agents = n_agents
        self.state_dim = state_dim
        self.action_mask_array = np.asarray(action_mask, dtype=bool)
        self.share_parameters = share_parameters
        self.use_intrinsic = use_intrinsic
        self.intrinsic_lr_schedule = intrinsic_lr_schedule
        self.net_arch = net_arch
        self.activation_fn = activation_fn
        self.ortho_init = ortho_init
        self.log_std_init = log_std_init
        self.intrinsic_reward_bound = intrinsic_reward_bound
        self.intrinsic_optimizer_class = intrinsic_optimizer_class
        self.intrinsic_optimizer_kwargs = intrinsic_optimizer_kwargs or {}

        mask = self.action_mask_array
        self.actor = GaussianActor(obs_dim, act_dim, arch["pi"], activation_fn, n_agents, share_parameters, mask, log_std_init)
        self.centralized_critic = mlp(state_dim, 1, arch["vf"], activation_fn, output_gain=1.0)
        policy_phase_params: list[nn.Parameter] = [*self.actor.parameters(), *self.centralized_critic.parameters()]
        if use_intrinsic:
            self.proxy_critic = AgentMLP(obs_dim, 1, arch["vf"], activation_fn, n_agents, share_parameters, output_gain=1.0)
            self.intrinsic_reward = IntrinsicReward(
                obs_dim, act_dim, arch["intrinsic"], activation_fn, n_agents, share_parameters, mask, intrinsic_reward_bound
            )
            policy_phase_params += list(self.proxy_critic.parameters())
        self.policy_phase_parameters = policy_phase_params  # what `optimizer` trains and the policy phase clips
        self.optimizer = self.optimizer_class(policy_phase_params, lr=lr_schedule(1), **self.optimizer_kwargs)
        if use_intrinsic:
            beta = (intrinsic_lr_schedule or lr_schedule)(1)
            self.intrinsic_optimizer = intrinsic_optimizer_class(
                self.intrinsic_reward.parameters(), lr=beta, **self.intrinsic_optimizer_kwargs
            )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            n_agents=self.n_agents,
            state_dim=self.state_dim,
            action_mask=self.action_mask_array,
            share_parameters=self.share_parameters,
            use_intrinsic=self.use_intrinsic,
            intrinsic_lr_schedule=self.intrinsic_lr_schedule,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            ortho_init=self.ortho_init,
            log_std_init=self.log_std_init,
            intrinsic_reward_bound=self.intrinsic_reward_bound,
            intrinsic_optimizer_class=self.intrinsic_optimizer_class,
            intrinsic_optimizer_kwargs=self.intrinsic_optimizer_kwargs,
            lr_schedule=constant_zero,  # placeholder: the optimizer state is restored separately
        )
        return data

    # --- values ---------------------------------------------------------------------------------------
    def predict_values(self, states: th.Tensor) -> th.Tensor:
        """Centralised values ``V(s)``, ``(...,)`` for states ``(..., state_dim)``."""
        return self.centralized_critic(states).squeeze(-1)

    def predict_proxy_values(self, obs: th.Tensor) -> th.Tensor:
        """Proxy values ``V^proxy(z)``, ``(..., n_agents)`` for observations ``(..., n_agents, obs_dim)``."""
        return self.proxy_critic(obs).squeeze(-1)

    # --- acting ---------------------------------------------------------------------------------------
    def _agent_major(self, observation: th.Tensor) -> th.Tensor:
        rows = observation.shape[0]
        if rows % self.n_agents != 0:
            raise ValueError(
                f"predict needs the observations of all {self.n_agents} agents of each env copy, in the VecEnv's "
                f"row order (agent i % n_agents), or a dict {{agent: observation}}; got {rows} rows."
            )
        return observation.reshape(rows // self.n_agents, self.n_agents, -1)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        obs = self._agent_major(observation.float())  # type: ignore[union-attr]
        actions, _ = self.actor.sample(obs, deterministic=deterministic)
        return actions.reshape(-1, actions.shape[-1])

    def forward(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:  # type: ignore[override]
        return self._predict(obs, deterministic)
