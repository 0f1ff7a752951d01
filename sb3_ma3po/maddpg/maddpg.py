"""MADDPG (Lowe et al. 2017) and FacMADDPG (de Witt et al. 2020) for cooperative continuous control."""

from __future__ import annotations

from typing import Any, ClassVar, cast

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from torch.nn import functional as F

from sb3_ma3po.common.off_policy import MultiAgentOffPolicyAlgorithm
from sb3_ma3po.common.utils import clip_grad_norms_
from sb3_ma3po.maddpg.policies import MADDPGPolicy, MlpPolicy


class MADDPG(MultiAgentOffPolicyAlgorithm):
    """Multi-Agent Deep Deterministic Policy Gradient with a centralised critic, for a cooperative team.

    Paper: "Multi-Agent Actor-Critic for Mixed Cooperative-Competitive Environments", Lowe et al. 2017, in the
    form the FACMAC paper (de Witt et al. 2020) benchmarks: deterministic decentralised actors ``μ^a(z^a)``,
    one centralised critic ``Q(s, u_1..u_n)`` on the global state and every agent's action (the team shares
    one reward, so one critic serves all agents).

    - critic: ``y = r + γ (1 − done) Q'(s', μ'(z'))`` with target networks; ``done`` only at terminations;
    - actors: each agent ascends ``Q(s, u_1..μ^a(z^a)..u_n)``, the other agents' actions taken from the
      replay buffer (MADDPG's per-agent gradient), all agents in one batched critic call;
    - targets: Polyak averaging with ``tau`` after every gradient step.

    Arguments: those of :class:`~sb3_ma3po.common.off_policy.base.MultiAgentOffPolicyAlgorithm`; ``policy_kwargs``
    go to :class:`~sb3_ma3po.maddpg.policies.MADDPGPolicy`.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    policy: MADDPGPolicy
    fixed_policy_kwargs: ClassVar[dict[str, Any]] = {"critic": "centralized"}
    aliases: ClassVar[tuple[str, ...]] = ("actor", "critic", "actor_target", "critic_target")
    # the policy's networks, by the aliases (set by _setup_model)
    actor: th.nn.Module
    critic: th.nn.Module
    actor_target: th.nn.Module
    critic_target: th.nn.Module

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []

    def _step(self, optimizer: th.optim.Optimizer, loss: th.Tensor, module: th.nn.Module) -> None:
        optimizer.zero_grad()
        loss.backward()
        clip_grad_norms_([list(module.parameters())], self.max_grad_norm)  # torch's, bit for bit, in fewer kernels
        optimizer.step()

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        policy = self.policy
        policy.set_training_mode(True)
        # the optimizers the policy sets on its networks (torch types a module's attributes as Tensor | Module)
        actor_optimizer = cast(th.optim.Optimizer, self.actor.optimizer)
        critic_optimizer = cast(th.optim.Optimizer, self.critic.optimizer)
        self._update_learning_rate([actor_optimizer, critic_optimizer])
        A = self.n_agents
        assert A is not None  # set with the env
        eye = th.eye(A, device=self.device).unsqueeze(-1)  # (A, A, 1): agent a's slot in variant a
        critic_losses, actor_losses = [], []
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            critic_loss = F.mse_loss(policy.q_total(data.observations, data.actions, data.states), self._td_target(data))
            self._step(critic_optimizer, critic_loss, self.critic)

            # Variant a replaces agent a's buffer action by μ^a(z^a): (B, A variants, A agents, act_dim).
            own = policy.greedy_scaled_actions(data.observations).unsqueeze(1)
            joint = eye * own + (1.0 - eye) * data.actions.unsqueeze(1)
            variants = (
                data.observations.unsqueeze(1).expand(-1, A, -1, -1),
                joint,
                data.states.unsqueeze(1).expand(-1, A, -1),
            )
            actor_loss = -policy.q_total(*variants).mean()
            self._step(actor_optimizer, actor_loss, self.actor)

            self._soft_update(self.critic, self.critic_target)
            self._soft_update(self.actor, self.actor_target)
            critic_losses.append(critic_loss.item())
            actor_losses.append(actor_loss.item())
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", np.mean(critic_losses))
        self.logger.record("train/actor_loss", np.mean(actor_losses))


class FacMADDPG(MADDPG):
    """FacMADDPG (de Witt et al. 2020): MADDPG whose single centralised critic is a monotonic QMIX mixing,
    conditioned on the state, of per-agent utilities ``Q^a(z^a, u^a)``; everything else is MADDPG's
    (``policy_kwargs=dict(mixer_kwargs=...)`` sets the mixer: ``embed_dim``, ``hypernet_layers``, ``hypernet_embed``).
    """

    fixed_policy_kwargs: ClassVar[dict[str, Any]] = {"critic": "factored"}
