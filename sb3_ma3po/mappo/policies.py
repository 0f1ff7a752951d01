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
from sb3_ma3po.common.torch_layers import AgentMLP, RunningNormalizer, mlp
from sb3_ma3po.common.utils import check_bool, check_net_arch, check_number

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

    action_mask: th.Tensor  # buffer (registered in __init__)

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


CRITIC_INPUTS = ("state", "agent_specific")


class CentralizedCritic(nn.Module):
    """The centralised critic ``V_ϕ``: one network for the whole team, one value per agent ``(..., n_agents)``.

    Its input is the global state (``"state"``: every agent of a copy gets the same value) or the agent-specific
    global state ``s ⊕ z^a ⊕ onehot(a)`` (``"agent_specific"``, Yu et al. 2022; the one-hot is the first layer's
    learned agent bias). Optionally the state is normalised by running statistics (``normalize_state``: the
    critic sees the raw state even under ``VecNormalize``, which normalises observations only) and the values
    by running statistics of the returns (``normalize_value``, MAPPO's ValueNorm): the network then predicts
    normalised values, :meth:`values` gives them in reward units.

    :param state_dim: size of the global state
    :param obs_dim: (padded) observation size
    :param n_agents: number of agents
    :param hidden: hidden layer sizes
    :param activation_fn: activation
    :param critic_input: ``"state"`` or ``"agent_specific"``
    :param normalize_state: running normalisation of the state input (clipped to ±10, as VecNormalize)
    :param normalize_value: running normalisation of the value targets
    :param ortho_init: orthogonal init (SB3's gains) or PyTorch's default
    :param layer_norm: a ``LayerNorm`` on the network's input
    """

    def __init__(
        self,
        state_dim: int,
        obs_dim: int,
        n_agents: int,
        hidden: list[int],
        activation_fn: type[nn.Module],
        critic_input: str = "state",
        normalize_state: bool = False,
        normalize_value: bool = False,
        ortho_init: bool = True,
        layer_norm: bool = False,
    ):
        super().__init__()
        if critic_input not in CRITIC_INPUTS:
            raise ValueError(f"critic_input must be one of {CRITIC_INPUTS}, got {critic_input!r}.")
        self.critic_input, self.n_agents = critic_input, n_agents
        if critic_input == "state":
            self.net: nn.Module = mlp(state_dim, 1, hidden, activation_fn, 1.0, ortho_init, layer_norm)
        else:
            self.net = AgentMLP(state_dim + obs_dim, 1, hidden, activation_fn, n_agents, True, 1.0, ortho_init, layer_norm)
        self.state_normalizer = RunningNormalizer(state_dim, clip=10.0) if normalize_state else None
        self.value_normalizer = RunningNormalizer(1) if normalize_value else None

    def forward(self, states: th.Tensor, obs: th.Tensor) -> th.Tensor:
        """The network's output ``(..., n_agents)`` for states ``(..., state_dim)`` and observations
        ``(..., n_agents, obs_dim)``: normalised values if ``normalize_value``."""
        if self.state_normalizer is not None:
            states = self.state_normalizer(states)
        if self.critic_input == "state":
            return self.net(states).expand(*states.shape[:-1], self.n_agents)
        per_agent = states.unsqueeze(-2).expand(*obs.shape[:-1], states.shape[-1])
        return self.net(th.cat([per_agent, obs], dim=-1)).squeeze(-1)

    def values(self, states: th.Tensor, obs: th.Tensor) -> th.Tensor:
        """``V(s)`` per agent in reward units."""
        out = self(states, obs)
        return out if self.value_normalizer is None else self.value_normalizer.denormalize(out)

    def normalize(self, values: th.Tensor) -> th.Tensor:
        """Values (or returns) in the network's output units."""
        return values if self.value_normalizer is None else self.value_normalizer(values)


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
    :param critic_input: the centralised critic's input: ``"state"`` (the global state) or ``"agent_specific"``
        (``s ⊕ z^a ⊕ onehot(a)``, one value per agent); see :class:`CentralizedCritic`
    :param normalize_state: running normalisation of the critic's state input (saved with the model)
    :param normalize_value: running normalisation of the value targets (MAPPO's ValueNorm; saved with the model)
    :param ortho_init: orthogonal initialisation with SB3's gains (``sqrt(2)`` hidden, 0.01 actions, 1 values), or
        PyTorch's default
    :param layer_norm: a ``LayerNorm`` on the input of the actors and the critic (HARL's feature normalisation)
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
        critic_input: str = "state",
        normalize_state: bool = False,
        normalize_value: bool = False,
        ortho_init: bool = True,
        layer_norm: bool = False,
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
        self.log_std_init = check_number("log_std_init", log_std_init)
        self.critic_input = critic_input
        self.normalize_state = check_bool("normalize_state", normalize_state)
        self.normalize_value = check_bool("normalize_value", normalize_value)
        self.ortho_init, self.layer_norm = check_bool("ortho_init", ortho_init), check_bool("layer_norm", layer_norm)
        check_net_arch(net_arch, type(self).__name__, self.networks)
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
            self.agent_mlp(self.obs_dim, self.act_dim, hidden["pi"], 0.01, self.ortho_init, self.layer_norm),
            self.action_mask_array,
            self.share_parameters,
            self.log_std_init,
        )
        self.centralized_critic = CentralizedCritic(
            self.state_dim, self.obs_dim, self.n_agents, hidden["vf"], self.activation_fn, self.critic_input,
            self.normalize_state, self.normalize_value, self.ortho_init, self.layer_norm,
        )  # fmt: skip

    def policy_phase_parameters(self) -> list[nn.Parameter]:
        """What ``optimizer`` trains and the policy phase clips: the actors and the critic(s)."""
        return [*self.actor.parameters(), *self.centralized_critic.parameters()]

    def optimizer_groups(self) -> list[list[nn.Parameter]]:
        """The parameter groups of ``optimizer``; the policy phase clips each group's gradients on its own. MAPPO has
        one: :meth:`policy_phase_parameters`."""
        return [self.policy_phase_parameters()]

    def _build_optimizers(self, lr_schedule: Schedule) -> None:
        groups = [{"params": params} for params in self.optimizer_groups()]
        # torch's Optimizer base takes no lr (Adam etc. do): SB3 ignores the same
        self.optimizer = self.optimizer_class(groups, lr=lr_schedule(1), **self.optimizer_kwargs)  # type: ignore[call-arg]
        self.clip_groups = [list(group["params"]) for group in self.optimizer.param_groups]

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            log_std_init=self.log_std_init,
            critic_input=self.critic_input,
            normalize_state=self.normalize_state,
            normalize_value=self.normalize_value,
            ortho_init=self.ortho_init,
            layer_norm=self.layer_norm,
        )
        return data

    def predict_values(self, states: th.Tensor, obs: th.Tensor) -> th.Tensor:
        """Centralised values ``V(s)`` (reward units), one per agent ``(..., n_agents)``, for states
        ``(..., state_dim)`` and observations ``(..., n_agents, obs_dim)``."""
        return self.centralized_critic.values(states, obs)

    def team_actions(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self.actor.sample(obs, deterministic=deterministic)[0]


MlpPolicy = MAPPOPolicy
