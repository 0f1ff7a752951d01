"""The base of the off-policy baselines' policies: actions in ``[-1, 1]``, target networks.

Actions live in ``[-1, 1]`` inside the networks and the replay buffer (``squash_output``: ``predict``
rescales them to the action bounds). Per-agent networks are :class:`~sb3_ma3po.common.torch_layers.AgentMLP`
(shared with an agent id, or stacked per agent); padded action dimensions are zeroed before any critic
or Q-network sees them.
"""

from __future__ import annotations

import copy
from typing import Any

import torch as th
from gymnasium import spaces

from sb3_ma3po.common.off_policy.mixers import QMixer
from sb3_ma3po.common.policies import MultiAgentPolicy
from sb3_ma3po.common.utils import ModuleT


def frozen_copy(module: ModuleT) -> ModuleT:
    """A target network: a copy of ``module`` that no optimizer trains (it follows by Polyak averaging)."""
    target = copy.deepcopy(module)
    target.requires_grad_(False)
    return target


class OffPolicyTeamPolicy(MultiAgentPolicy):
    """:class:`~sb3_ma3po.common.policies.MultiAgentPolicy` with squashed actions and two hidden layers of 64
    by default; subclasses implement :meth:`greedy_scaled_actions` and :meth:`q_total`.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param net_arch: hidden layer sizes of every network (default ``[64, 64]``)
    :param mixer_kwargs: :class:`~sb3_ma3po.common.off_policy.mixers.QMixer` arguments (``embed_dim``,
        ``hypernet_layers``, ``hypernet_embed``) where the policy mixes utilities with QMIX
    :param kwargs: :class:`~sb3_ma3po.common.policies.MultiAgentPolicy`'s team arguments (``n_agents``,
        ``state_dim``, ``action_mask``, ``share_parameters``, ``activation_fn``, ``optimizer_class``, ...)
    """

    action_mask: th.Tensor  # buffer (registered in __init__)

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        net_arch: list[int] | None = None,
        mixer_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ):
        if net_arch is not None and (
            not isinstance(net_arch, (list, tuple))
            or not all(isinstance(size, int) and not isinstance(size, bool) and size > 0 for size in net_arch)
        ):
            raise ValueError(
                f"net_arch of {type(self).__name__}: expected a list of hidden layer sizes, the same for every actor "
                f"and critic (e.g. [64, 64]), got {net_arch!r}; SB3's per-network dict (pi=..., qf=...) is not supported."
            )
        hidden = [64, 64] if net_arch is None else list(net_arch)
        if kwargs.get("optimizer_kwargs") is None and kwargs.get("optimizer_class", th.optim.Adam) is th.optim.Adam:
            # as MAPPO's: the fused kernel instead of Adam's per-tensor loop, which is what a small net's step costs on a
            # CPU (0.64 -> 0.29 ms per step of COVDN's Q-network here; the same update, rounded differently)
            kwargs["optimizer_kwargs"] = {"fused": True}
        super().__init__(observation_space, action_space, net_arch=hidden, squash_output=True, **kwargs)
        self.register_buffer("action_mask", th.as_tensor(self.action_mask_array, dtype=th.float32))
        self.mixer_kwargs = dict(mixer_kwargs or {})

    def qmix_mixer(self) -> QMixer:
        """A monotonic QMIX mixer of the team's utilities on the state (``mixer_kwargs`` set its sizes)."""
        return QMixer(self.n_agents, self.state_dim, **self.mixer_kwargs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "mixer_kwargs": self.mixer_kwargs}

    def greedy_scaled_actions(self, obs: th.Tensor, target: bool = False) -> th.Tensor:
        """``(..., n_agents, act_dim)`` greedy actions in ``[-1, 1]`` for ``(..., n_agents, obs_dim)`` observations
        (of the target networks if ``target``)."""
        raise NotImplementedError

    def q_total(self, obs: th.Tensor, actions: th.Tensor, states: th.Tensor, target: bool = False) -> th.Tensor:
        """The team's ``Q(s, z, u)`` of joint actions (``[-1, 1]``; padded dimensions zeroed here), ``(...,)``."""
        raise NotImplementedError

    def team_actions(self, obs: th.Tensor, deterministic: bool = False) -> th.Tensor:
        return self.greedy_scaled_actions(obs)
