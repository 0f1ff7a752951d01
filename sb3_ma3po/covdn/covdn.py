"""COVDN and COMIX (de Witt et al. 2020): value factorisation with cross-entropy-method greedy actions."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from stable_baselines3.common.policies import BasePolicy
from torch import nn
from torch.nn import functional as F

from sb3_ma3po.common.off_policy import MultiAgentOffPolicyAlgorithm
from sb3_ma3po.common.torch_layers import AgentMLP
from sb3_ma3po.common.utils import clip_grad_norms_
from sb3_ma3po.covdn.policies import CEMQPolicy, MlpPolicy


class COVDN(MultiAgentOffPolicyAlgorithm):
    """COVDN: per-agent ``Q^a(z^a, u^a)`` summed into ``Q_tot`` (VDN), greedy actions by the cross-entropy method.

    Paper: "Deep Multi-Agent Reinforcement Learning for Decentralized Continuous Cooperative Control",
    de Witt et al. 2020. There is no actor: each agent acts (and forms its target) by maximising its own
    ``Q^a`` over the action box with CEM (:func:`~sb3_ma3po.common.off_policy.cem.cem_argmax`; 64 samples, 6 elites,
    2 iterations as FACMAC), which maximises ``Q_tot`` because the mixing is monotonic.
    ``y = r + γ (1 − done) Q'_tot(s', z', CEM-argmax Q'^a(z'^a, ·))`` with target networks (Polyak ``tau``).

    Arguments: those of :class:`~sb3_ma3po.common.off_policy.base.MultiAgentOffPolicyAlgorithm`; ``policy_kwargs``
    go to :class:`~sb3_ma3po.covdn.policies.CEMQPolicy`.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    policy: CEMQPolicy
    fixed_policy_kwargs: ClassVar[dict[str, Any]] = {"mixer": "vdn"}
    aliases: ClassVar[tuple[str, ...]] = ("q_net", "q_net_target", "mixer", "mixer_target")
    # the policy's networks, by the aliases (set by _setup_model)
    q_net: AgentMLP
    q_net_target: AgentMLP
    mixer: nn.Module
    mixer_target: nn.Module

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            loss = F.mse_loss(policy.q_total(data.observations, data.actions, data.states), self._td_target(data))
            policy.optimizer.zero_grad()
            loss.backward()
            clip_grad_norms_([[*self.q_net.parameters(), *self.mixer.parameters()]], self.max_grad_norm)
            policy.optimizer.step()
            self._soft_update(self.q_net, self.q_net_target)
            self._soft_update(self.mixer, self.mixer_target)
            losses.append(loss.item())
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))


class COMIX(COVDN):
    """COMIX (de Witt et al. 2020): COVDN with the monotonic QMIX mixer on the state instead of the sum
    (``policy_kwargs=dict(mixer_kwargs=...)``: ``embed_dim``, ``hypernet_layers``, ``hypernet_embed``)."""

    fixed_policy_kwargs: ClassVar[dict[str, Any]] = {"mixer": "qmix"}
