"""MA3PO's policy: MAPPO's actors and centralised critic, plus per-agent proxy critics and the intrinsic reward η."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_ma3po.common.torch_layers import AgentMLP
from sb3_ma3po.mappo.policies import MAPPOPolicy


class IntrinsicReward(nn.Module):
    """The intrinsic-reward head ``r_in = η(z, u)``, bounded as ``bound · tanh(x / bound)`` (as LIIR does).

    Padded action dimensions are zeroed before they enter, so they cannot change ``r_in``.

    :param net: per-agent MLP ``[z, u] → x`` (``(..., n_agents, obs_dim + act_dim) → (..., n_agents, 1)``)
    :param action_mask: ``(n_agents, act_dim)`` 1 on each agent's own action dimensions, 0 on padding
    :param bound: ``|r_in| < bound``
    """

    def __init__(self, net: AgentMLP, action_mask: np.ndarray, bound: float):
        super().__init__()
        self.net = net
        self.bound = float(bound)
        self.register_buffer("action_mask", th.as_tensor(action_mask, dtype=th.float32))

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        x = self.net(th.cat([obs, actions * self.action_mask], dim=-1)).squeeze(-1)
        return self.bound * th.tanh(x / self.bound)


class MA3POPolicy(MAPPOPolicy):
    """:class:`~sb3_ma3po.mappo.policies.MAPPOPolicy` plus proxy critics ``V^proxy_φ(z)`` and ``η(z, u)``.

    ``optimizer`` (learning rate α) trains the actors and both critics; ``intrinsic_optimizer`` (β) trains
    ``η`` only.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param lr_schedule: learning rate schedule of ``optimizer`` (α)
    :param intrinsic_lr_schedule: learning rate schedule of ``intrinsic_optimizer`` (β)
    :param intrinsic_reward_bound: ``|r_in| < bound``
    :param intrinsic_optimizer_class: optimizer of ``η``
    :param intrinsic_optimizer_kwargs: its keyword arguments
    :param kwargs: :class:`~sb3_ma3po.mappo.policies.MAPPOPolicy`'s arguments; ``net_arch`` may be a
        ``dict(pi=..., vf=..., intrinsic=...)`` (``vf`` sizes both critics), and ``share_parameters`` applies to
        the actors, the proxy critics and ``η``
    """

    networks: ClassVar[tuple[str, ...]] = ("pi", "vf", "intrinsic")

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        intrinsic_lr_schedule: Schedule | None = None,
        intrinsic_reward_bound: float = 10.0,
        intrinsic_optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        intrinsic_optimizer_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        self.intrinsic_lr_schedule = intrinsic_lr_schedule
        self.intrinsic_reward_bound = intrinsic_reward_bound
        self.intrinsic_optimizer_class = intrinsic_optimizer_class
        self.intrinsic_optimizer_kwargs = intrinsic_optimizer_kwargs or {}
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build_networks(self) -> None:
        super()._build_networks()
        hidden = self.hidden_sizes
        self.proxy_critic = self.agent_mlp(self.obs_dim, 1, hidden["vf"])
        self.intrinsic_reward = IntrinsicReward(
            self.agent_mlp(self.obs_dim + self.act_dim, 1, hidden["intrinsic"]),
            self.action_mask_array,
            self.intrinsic_reward_bound,
        )

    def policy_phase_parameters(self) -> list[nn.Parameter]:
        return [*super().policy_phase_parameters(), *self.proxy_critic.parameters()]

    def _build_optimizers(self, lr_schedule: Schedule) -> None:
        super()._build_optimizers(lr_schedule)
        beta = (self.intrinsic_lr_schedule or lr_schedule)(1)
        self.intrinsic_optimizer = self.intrinsic_optimizer_class(
            self.intrinsic_reward.parameters(), lr=beta, **self.intrinsic_optimizer_kwargs
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            intrinsic_lr_schedule=self.intrinsic_lr_schedule,
            intrinsic_reward_bound=self.intrinsic_reward_bound,
            intrinsic_optimizer_class=self.intrinsic_optimizer_class,
            intrinsic_optimizer_kwargs=self.intrinsic_optimizer_kwargs,
        )
        return data

    def predict_proxy_values(self, obs: th.Tensor) -> th.Tensor:
        """Proxy values ``V^proxy(z)``, ``(..., n_agents)`` for observations ``(..., n_agents, obs_dim)``."""
        return self.proxy_critic(obs).squeeze(-1)


MlpPolicy = MA3POPolicy
