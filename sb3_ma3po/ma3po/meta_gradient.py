"""The meta-gradient of MA3PO: how the intrinsic reward ``η`` should change to increase ``J^PPO``.

``docs/algorithm.md``, §Meta-gradient (thesis eq. 4.5-4.7):

1. ``d = ∇_θ J^PPO(θ_upd)``: the gradient of the clipped surrogate with the *extrinsic* advantage
   ``Â^ex``, ratio ``π_θupd / π_θold`` (eq. 4.6 is exactly this gradient) — :func:`ppo_objective_gradient`;
2. the policy step linearised around ``θ_old``,
   ``θ_upd ≈ θ_old + α · mean_t ∇_θ log π_θold(u_t|z_t) · A^proxy_t`` with the one-step proxy advantage
   ``A^proxy_t = r_t + λ r_in,t + γ(1 − done_t) V^proxy(z_{t+1}) − V^proxy(z_t)`` (eq. 4.3), so
   ``∂A^proxy_t / ∂r_in,t = λ``;
3. the chain rule: ``∇_η J^PPO = mean_t c_t ∇_η r_in,t`` with the per-sample scalar
   ``c_t = α λ ⟨d, ∇_θ log π_θold(u_t|z_t)⟩`` — one Jacobian-vector product of ``log π`` along ``d``
   (:func:`meta_coefficients`), not a second-order graph through the whole update;
4. ``η`` ascends ``mean_t c_t r_in,t`` (:func:`intrinsic_surrogate`), whose gradient is step 3's.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch as th
from torch import nn
from torch.func import functional_call, jvp

from sb3_ma3po.mappo.mappo import clipped_surrogate

Parameters = dict[str, th.Tensor]


@dataclass
class Linearization:
    """The policy step linearised around ``θ_old``: what the meta-gradient differentiates (step 2 above).

    :param old_params: ``θ_old``, the actor's parameters that collected the samples (by name)
    :param observations: ``(N, n_agents, obs_dim)`` the samples' observations
    :param actions: ``(N, n_agents, act_dim)`` their actions
    :param step_size: ``α``, the learning rate of the policy step
    """

    old_params: Parameters
    observations: th.Tensor
    actions: th.Tensor
    step_size: float


def ppo_objective_gradient(
    actor: nn.Module,
    observations: th.Tensor,
    actions: th.Tensor,
    old_log_prob: th.Tensor,
    advantages: th.Tensor,
    clip_range: float,
) -> tuple[th.Tensor, Parameters]:
    """``J^PPO`` at the actor's current parameters and ``d = ∇_θ J^PPO`` (eq. 4.6), one tensor per parameter."""
    params = dict(actor.named_parameters())
    with th.enable_grad():
        objective = clipped_surrogate(actor(observations, actions), old_log_prob, advantages, clip_range)
        grads = th.autograd.grad(objective, list(params.values()))
    return objective.detach(), dict(zip(params, grads))


def meta_coefficients(
    actor: nn.Module,
    old_params: Parameters,
    direction: Parameters,
    observations: th.Tensor,
    actions: th.Tensor,
    step_size: float,
    intrinsic_coef: float,
) -> th.Tensor:
    """``c_t = α λ ⟨d, ∇_θ log π_θold(u_t|z_t)⟩`` for every sample, by one forward-mode JVP.

    :param actor: module whose ``forward(observations, actions)`` is ``log π``
    :param old_params: ``θ_old``, the parameters that collected the samples (by name)
    :param direction: ``d`` (by name, same shapes)
    :param step_size: ``α``, the learning rate of the policy step
    :param intrinsic_coef: ``λ``
    :return: ``c`` shaped like ``log π`` (``(..., n_agents)``)
    """
    names = list(old_params)

    def log_prob(*params: th.Tensor) -> th.Tensor:
        return functional_call(actor, dict(zip(names, params)), (observations, actions))

    primals = tuple(old_params[name].detach() for name in names)
    tangents = tuple(direction[name].detach() for name in names)
    _, directional_derivative = jvp(log_prob, primals, tangents)
    return step_size * intrinsic_coef * directional_derivative


def intrinsic_surrogate(coefficients: th.Tensor, intrinsic_rewards: th.Tensor) -> th.Tensor:
    """``mean_t c_t · r_in,t``: its gradient in ``η`` is ``∇_η J^PPO`` (``c`` held fixed)."""
    return (coefficients.detach() * intrinsic_rewards).mean()
