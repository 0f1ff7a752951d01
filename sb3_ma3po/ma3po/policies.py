"""MA3PO's policy: MAPPO's actors and centralised critic, plus per-agent proxy critics and the intrinsic reward η."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_ma3po.common.torch_layers import AgentMLP, RunningNormalizer
from sb3_ma3po.common.utils import check_number
from sb3_ma3po.mappo.policies import MAPPOPolicy


class IntrinsicReward(nn.Module):
    """The intrinsic-reward head ``r_in = η(z, u)``, bounded as ``bound · tanh(x / bound)`` (as LIIR does).

    Padded action dimensions are zeroed before they enter, so they cannot change ``r_in``.

    :param net: per-agent MLP ``[z, u] → x`` (``(..., n_agents, obs_dim + act_dim) → (..., n_agents, 1)``)
    :param action_mask: ``(n_agents, act_dim)`` 1 on each agent's own action dimensions, 0 on padding
    :param bound: ``|r_in| < bound``
    """

    action_mask: th.Tensor  # buffer (registered in __init__)

    def __init__(self, net: AgentMLP, action_mask: np.ndarray, bound: float):
        super().__init__()
        self.net = net
        self.bound = float(bound)
        self.register_buffer("action_mask", th.as_tensor(action_mask, dtype=th.float32))

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        x = self.net(th.cat([obs, actions * self.action_mask], dim=-1)).squeeze(-1)
        return self.bound * th.tanh(x / self.bound)


PROXY_CRITICS = ("centralized", "local")


class MA3POPolicy(MAPPOPolicy):
    """:class:`~sb3_ma3po.mappo.policies.MAPPOPolicy` plus a proxy critic and the intrinsic reward ``η(z, u)``.

    The proxy critic (``docs/algorithm.md``, §Modules) is

    - ``"centralized"`` (default): ``V^proxy_a = V(s) + w · U_a``, the centralised critic plus a per-agent
      intrinsic-return head ``U_a`` on the agent-specific state ``s ⊕ z^a ⊕ onehot(a)`` (the critic's state
      normalisation applied), so the proxy advantage is MAPPO's plus ``w`` times the intrinsic one and with
      ``w = 0`` MA3PO is MAPPO; ``U`` has its own optimizer group (its own gradient clipping), so it never
      changes the actors' and the critic's steps;
    - ``"local"``: the thesis' ``V^proxy(z^a)`` on the agent's own observation, trained with the actors and the
      critic in one clipped group (eq. 4.2-4.3).

    ``optimizer`` (learning rate α) trains the actors and both critics; ``intrinsic_optimizer`` (β) trains
    ``η`` and, in a second group at its own learning rate, the learned offset ``intrinsic_offset`` if there is one.
    ``reward_stats`` keeps the running statistics of the team reward, the scale of a relative ``λ``.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param lr_schedule: learning rate schedule of ``optimizer`` (α)
    :param intrinsic_lr_schedule: learning rate schedule of ``intrinsic_optimizer`` (β)
    :param intrinsic_reward_bound: ``|r_in| < bound``
    :param intrinsic_optimizer_class: optimizer of ``η``
    :param intrinsic_optimizer_kwargs: its keyword arguments
    :param proxy_critic: ``"centralized"`` (``V + w U`` on the agent-specific state) or ``"local"`` (the thesis')
    :param intrinsic_offset_lr: ``None`` (default): no learned offset (``intrinsic_offset`` is ``None``); a number:
        a learned scalar ``intrinsic_offset`` added to every ``r_in``, trained by ``intrinsic_optimizer`` at this
        learning rate
    :param intrinsic_offset_init: the learned offset's initial value
    :param kwargs: :class:`~sb3_ma3po.mappo.policies.MAPPOPolicy`'s arguments; ``net_arch`` may be a
        ``dict(pi=..., vf=..., intrinsic=...)`` (``vf`` sizes both critics), and ``share_parameters`` applies to
        the actors, the proxy critics and ``η``
    """

    networks: ClassVar[tuple[str, ...]] = ("pi", "vf", "intrinsic")
    intrinsic_offset: nn.Parameter | None  # registered in _build_networks

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        intrinsic_lr_schedule: Schedule | None = None,
        intrinsic_reward_bound: float = 10.0,
        intrinsic_optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        intrinsic_optimizer_kwargs: dict[str, Any] | None = None,
        proxy_critic: str = "centralized",
        intrinsic_offset_lr: float | None = None,
        intrinsic_offset_init: float = 0.0,
        **kwargs: Any,
    ):
        if proxy_critic not in PROXY_CRITICS:
            raise ValueError(f"proxy_critic must be one of {PROXY_CRITICS}, got {proxy_critic!r}.")
        self.proxy_critic_kind = proxy_critic
        self.intrinsic_lr_schedule = intrinsic_lr_schedule
        self.intrinsic_reward_bound = check_number("intrinsic_reward_bound", intrinsic_reward_bound, 0, open_low=True)
        self.intrinsic_optimizer_class = intrinsic_optimizer_class
        self.intrinsic_optimizer_kwargs = intrinsic_optimizer_kwargs or {}
        self.intrinsic_offset_lr = check_number("intrinsic_offset_lr", intrinsic_offset_lr, 0, open_low=True, none=True)
        self.intrinsic_offset_init = check_number("intrinsic_offset_init", intrinsic_offset_init)
        super().__init__(observation_space, action_space, lr_schedule, **kwargs)

    def _build_networks(self) -> None:
        super()._build_networks()
        hidden = self.hidden_sizes
        # U_a(s, z^a) (centralised) or the thesis' V^proxy(z^a) (local); like every network of the team, shared with
        # an agent id or one per agent (share_parameters)
        proxy_input = self.state_dim + self.obs_dim if self.proxy_critic_kind == "centralized" else self.obs_dim
        self.proxy_critic = self.agent_mlp(proxy_input, 1, hidden["vf"], 1.0, self.ortho_init, self.layer_norm)
        self.intrinsic_reward = IntrinsicReward(
            self.agent_mlp(self.obs_dim + self.act_dim, 1, hidden["intrinsic"], 1.0, self.ortho_init, self.layer_norm),
            self.action_mask_array,
            self.intrinsic_reward_bound,
        )
        self.reward_stats = RunningNormalizer(1)
        learned = self.intrinsic_offset_lr is not None
        offset = nn.Parameter(th.tensor(self.intrinsic_offset_init, dtype=th.float32)) if learned else None
        self.register_parameter("intrinsic_offset", offset)

    def policy_phase_parameters(self) -> list[nn.Parameter]:
        if self.proxy_critic_kind == "local":
            return [*super().policy_phase_parameters(), *self.proxy_critic.parameters()]
        return super().policy_phase_parameters()

    def optimizer_groups(self) -> list[list[nn.Parameter]]:
        groups = super().optimizer_groups()
        return groups if self.proxy_critic_kind == "local" else [*groups, list(self.proxy_critic.parameters())]

    def _build_optimizers(self, lr_schedule: Schedule) -> None:
        super()._build_optimizers(lr_schedule)
        beta = (self.intrinsic_lr_schedule or lr_schedule)(1)
        groups: list[dict[str, Any]] = [{"params": list(self.intrinsic_reward.parameters())}]
        if self.intrinsic_offset is not None:
            groups.append({"params": [self.intrinsic_offset], "lr": self.intrinsic_offset_lr})
        self.intrinsic_optimizer = self.intrinsic_optimizer_class(  # type: ignore[call-arg]  # Optimizer's base: no lr
            groups, lr=beta, **self.intrinsic_optimizer_kwargs
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            intrinsic_lr_schedule=self.intrinsic_lr_schedule,
            intrinsic_reward_bound=self.intrinsic_reward_bound,
            intrinsic_optimizer_class=self.intrinsic_optimizer_class,
            intrinsic_optimizer_kwargs=self.intrinsic_optimizer_kwargs,
            proxy_critic=self.proxy_critic_kind,
            intrinsic_offset_lr=self.intrinsic_offset_lr,
            intrinsic_offset_init=self.intrinsic_offset_init,
        )
        return data

    def predict_proxy_values(self, states: th.Tensor, obs: th.Tensor) -> th.Tensor:
        """The proxy critic's values ``(..., n_agents)`` for states ``(..., state_dim)`` and observations
        ``(..., n_agents, obs_dim)``: ``U_a(s, z^a)`` (the intrinsic return, ``"centralized"``) or ``V^proxy(z^a)``
        (``"local"``)."""
        if self.proxy_critic_kind == "local":
            return self.proxy_critic(obs).squeeze(-1)
        normalizer = self.centralized_critic.state_normalizer
        if normalizer is not None:
            states = normalizer(states)
        per_agent = states.unsqueeze(-2).expand(*obs.shape[:-1], states.shape[-1])
        return self.proxy_critic(th.cat([per_agent, obs], dim=-1)).squeeze(-1)


MlpPolicy = MA3POPolicy
