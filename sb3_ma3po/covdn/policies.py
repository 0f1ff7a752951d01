"""COVDN's and COMIX's policy: per-agent Q-networks, a mixer, greedy actions by the cross-entropy method."""

from __future__ import annotations

from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import Schedule
from torch import nn

from sb3_ma3po.common.off_policy.cem import cem_argmax, cem_noise
from sb3_ma3po.common.off_policy.mixers import VDNMixer
from sb3_ma3po.common.off_policy.policies import OffPolicyTeamPolicy, frozen_copy


class CEMQPolicy(OffPolicyTeamPolicy):
    """Per-agent ``Q^a(z^a, u^a)`` with a mixer (``"vdn"``: COVDN, ``"qmix"``: COMIX); greedy actions by CEM.

    Because both mixers are monotonic in every ``Q^a``, each agent maximising its own ``Q^a`` maximises
    ``Q_tot``: the CEM runs per agent, decentralised.

    :param observation_space: the common (padded) per-agent observation space
    :param action_space: the common (padded) per-agent action space
    :param lr_schedule: learning rate schedule of the optimizer
    :param mixer: ``"vdn"`` or ``"qmix"``
    :param cem_samples: candidates per CEM iteration (FACMAC: 64)
    :param cem_elites: elites kept per iteration (FACMAC: 6)
    :param cem_iterations: CEM iterations (FACMAC: 2)
    :param kwargs: the team's sizes, ``net_arch`` of the Q-networks (default ``[64, 64]``), ``share_parameters``
        (one Q-network for all agents with an agent id, or one each), ``mixer_kwargs`` (COMIX's mixer),
        ``activation_fn``, ``optimizer_class`` and ``optimizer_kwargs`` (see
        :class:`~sb3_ma3po.common.off_policy.policies.OffPolicyTeamPolicy`)
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        mixer: str = "vdn",
        cem_samples: int = 64,
        cem_elites: int = 6,
        cem_iterations: int = 2,
        **kwargs: Any,
    ):
        super().__init__(observation_space, action_space, **kwargs)
        optimizer_class = self.optimizer_class
        if mixer not in ("vdn", "qmix"):
            raise ValueError(f"mixer must be 'vdn' or 'qmix', got {mixer!r}.")
        self.mixer_kind = mixer
        self.cem = {"n_samples": cem_samples, "n_elites": cem_elites, "n_iterations": cem_iterations}
        # fixed CEM draws (saved with the model): greedy actions are a function of the observation alone
        self.register_buffer("cem_noise", cem_noise(cem_iterations, cem_samples, self.act_dim))
        self.q_net = self.agent_mlp(self.obs_dim + self.act_dim, 1, self.net_arch)
        self.mixer: nn.Module = VDNMixer() if mixer == "vdn" else self.qmix_mixer()
        self.q_net_target, self.mixer_target = frozen_copy(self.q_net), frozen_copy(self.mixer)
        self.optimizer = optimizer_class(
            [*self.q_net.parameters(), *self.mixer.parameters()], lr=lr_schedule(1), **self.optimizer_kwargs
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {
            **super()._get_constructor_parameters(),
            "mixer": self.mixer_kind,
            "cem_samples": self.cem["n_samples"],
            "cem_elites": self.cem["n_elites"],
            "cem_iterations": self.cem["n_iterations"],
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


MlpPolicy = CEMQPolicy
