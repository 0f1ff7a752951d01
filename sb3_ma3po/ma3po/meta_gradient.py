"""The meta-gradient of MA3PO: how the intrinsic reward ``η`` should change to increase ``J^PPO``.

``docs/algorithm.md``, §Meta-gradient and §Estimators (thesis eq. 4.5-4.7). ``J^PPO(θ_upd)`` is the clipped
surrogate with the *extrinsic* advantage at the policy the policy phase produced; ``θ_upd`` depends on ``η``
through the intrinsic rewards ``r_in = η(z, u)`` in the proxy advantage, which is **linear** in them:

``Â^proxy = Â^ex + w · L(r_in)`` (centralised proxy critic) or ``GAE(r + w·r_in; V^proxy)`` (local, the thesis'),

with ``w`` the intrinsic reward's weight and ``L`` the GAE operator — the discounted sum
``L(x)_t = Σ_{s ≥ t} (γλ)^(s-t) x_s`` within an episode (:func:`gae_operator`). Every estimator below gives
``g = ∂J^PPO/∂r_in`` for the samples of the phase; ``∇_η J^PPO = Σ g · ∇_η r_in`` is one backward pass
through ``η`` (:func:`intrinsic_surrogate`). They differ in how ``θ_upd`` is taken to depend on ``r_in``:

- ``"linear"`` (the thesis' reading, eq. 4.7): one full-batch SGD step of size ``α`` on one-step advantages,
  ``g_t = α w ⟨d, ∇_θ log π_θold(u_t|z_t)⟩ / (N n_agents)`` with ``d = ∇_θ J^PPO(θ_upd)`` — one Jacobian-vector
  product (:func:`linear_coefficients`);
- ``"preconditioned"``: the phase's actual steps linearised — ``K`` Adam steps of size ``α``, each preconditioned
  by ``1/(sqrt(v̂)+ε)`` (Adam's second moments after the phase), scaled by the mean gradient-clipping factor, on
  GAE advantages normalised over the batch: ``g = α K κ (w/σ_A) Lᵀ(centre(⟨P ⊙ d, ∇_θ log π_θold⟩)) / (N n_agents)``
  (:func:`preconditioned_coefficients`);
- ``"unrolled"``: differentiation through the last ``K`` minibatch steps of the actual phase, replayed
  functionally (same minibatches, losses, clipping and Adam state; :func:`replay_policy_phase`), the earlier steps
  held fixed. Replaying *every* step in float64 gives the true meta-gradient, the yardstick of
  ``scripts/meta_gradient_fidelity.py``.
"""

from __future__ import annotations

import collections
import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th
from torch import nn
from torch.func import functional_call, jvp

from sb3_ma3po.common.utils import ModuleT
from sb3_ma3po.mappo.buffers import discounted_cumsum
from sb3_ma3po.mappo.mappo import clipped_surrogate

Parameters = dict[str, th.Tensor]
META_GRADIENTS = ("linear", "preconditioned", "unrolled")


# --- the GAE operator ------------------------------------------------------------------------------
def gae_operator(x: th.Tensor, next_non_terminal: th.Tensor, decay: float) -> th.Tensor:
    """``L(x)_t = x_t + decay · nnt_t · L(x)_{t+1}``: GAE of per-step terms ``x`` ``(T, ...)`` (``decay = γλ``).

    :param x: ``(T, n_envs, n_agents)`` per-step terms (rewards' share of the TD errors)
    :param next_non_terminal: ``(T, n_envs, 1)`` 0 where step ``t`` ended an episode
    :param decay: ``γ λ_GAE``
    """
    out = th.empty_like(x)
    running = th.zeros_like(x[0])
    for t in reversed(range(x.shape[0])):
        running = x[t] + decay * next_non_terminal[t] * running
        out[t] = running
    return out


def gae_operator_transpose(y: th.Tensor, next_non_terminal: th.Tensor, decay: float) -> th.Tensor:
    """``Lᵀ(y)_s = y_s + decay · nnt_{s-1} · Lᵀ(y)_{s-1}``: how a sensitivity to the advantages spreads back onto
    the per-step terms that made them (the adjoint of :func:`gae_operator`). Not differentiable (no estimator
    differentiates it): the recursion runs forwards in time as :func:`discounted_cumsum` on the reversed steps."""
    y_np = y.detach().cpu().numpy()
    nnt = next_non_terminal.detach().cpu().numpy().astype(y_np.dtype)
    coef = decay * np.concatenate([np.zeros_like(nnt[:1]), nnt[:-1]], axis=0)  # decay · nnt_{s-1}, 0 at s = 0
    out = discounted_cumsum(y_np[::-1], coef[::-1])[::-1]
    return th.as_tensor(np.ascontiguousarray(out), device=y.device)


# --- J^PPO and d -----------------------------------------------------------------------------------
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


def _log_prob_jvp(
    actor: nn.Module, params: Parameters, tangent: Parameters, observations: th.Tensor, actions: th.Tensor
) -> th.Tensor:
    """``⟨tangent, ∇_θ log π_θ(u|z)⟩`` for every sample at ``θ = params``: one forward-mode JVP."""
    names = list(params)

    def log_prob(*values: th.Tensor) -> th.Tensor:
        return functional_call(actor, dict(zip(names, values)), (observations, actions))

    primals = tuple(params[name].detach() for name in names)
    tangents = tuple(tangent[name].detach() for name in names)
    return jvp(log_prob, primals, tangents)[1]


# --- the estimators --------------------------------------------------------------------------------
def linear_coefficients(
    actor: nn.Module,
    old_params: Parameters,
    direction: Parameters,
    observations: th.Tensor,
    actions: th.Tensor,
    step_size: float,
    intrinsic_weight: float,
) -> th.Tensor:
    """The thesis' estimator: ``c_t = α w ⟨d, ∇_θ log π_θold(u_t|z_t)⟩`` per sample; ``∇_η J = mean_t c_t ∇_η r_in,t``.

    :param actor: module whose ``forward(observations, actions)`` is ``log π``
    :param old_params: ``θ_old``, the parameters that collected the samples (by name)
    :param direction: ``d`` (by name, same shapes)
    :param observations: ``(N, n_agents, obs_dim)``
    :param actions: ``(N, n_agents, act_dim)``
    :param step_size: ``α``, the learning rate of the policy step
    :param intrinsic_weight: ``w``, the intrinsic reward's weight in the proxy reward (``λ``, times the reward scale)
    :return: ``c`` shaped like ``log π``, ``(N, n_agents)``
    """
    return step_size * intrinsic_weight * _log_prob_jvp(actor, old_params, direction, observations, actions)


def intrinsic_surrogate(coefficients: th.Tensor, intrinsic_rewards: th.Tensor) -> th.Tensor:
    """``mean_t c_t · r_in,t``: its gradient in ``η`` is ``∇_η J^PPO`` (``c`` held fixed)."""
    return (coefficients.detach() * intrinsic_rewards).mean()


@dataclass
class PolicyPhaseRecord:
    """What the meta step needs of one policy phase (recorded by :class:`PhaseRecorder`).

    :param old_params: ``θ_old``: every parameter the phase's optimizer group 0 trains, before the phase
    :param actor_names: the names (in ``old_params``, ``policy.``-relative) of the actor's parameters
    :param observations: ``(N, n_agents, obs_dim)`` the phase's samples
    :param actions: ``(N, n_agents, act_dim)``
    :param next_non_terminal: ``(T, n_envs, 1)`` episode boundaries of the rollout (for the GAE operator)
    :param decay: ``γ λ_GAE``
    :param intrinsic_weight: ``w``
    :param proxy_returns_weight: how much of ``L(r_in)`` the proxy critic's targets hold (1 or ``w``)
    :param step_size: ``α``
    :param n_steps: optimizer steps the phase took (``K``)
    :param clip_factor: mean gradient-clipping factor ``min(1, max_norm / ‖g‖)`` over the steps
    :param preconditioner: ``1/(sqrt(v̂) + ε)`` of Adam after the phase, by actor parameter name (``None``: not Adam)
    :param advantage_std: std of the proxy advantage over the batch (what normalisation divides by; 1 without it)
    :param normalized: whether the phase normalised its advantages (which centres them)
    :param snapshots: ``(step, parameters, optimizer state)`` before each of the last steps kept (unrolled)
    :param batch_indices: the minibatch index tensors of every step, in order
    :param data: the phase's flat sample tensors (for a replay)
    """

    old_params: Parameters
    actor_names: list[str]
    observations: th.Tensor
    actions: th.Tensor
    next_non_terminal: th.Tensor
    decay: float
    intrinsic_weight: float
    proxy_returns_weight: float
    step_size: float
    n_steps: int = 0
    clip_factor: float = 1.0
    preconditioner: Parameters | None = None
    advantage_std: float = 1.0
    normalized: bool = True
    snapshots: list[tuple[int, Parameters, dict]] = field(default_factory=list)
    batch_indices: list[th.Tensor] = field(default_factory=list)
    data: dict[str, th.Tensor] = field(default_factory=dict)


def preconditioned_coefficients(actor: nn.Module, record: PolicyPhaseRecord, direction: Parameters) -> th.Tensor:
    """``g = ∂J/∂r_in`` ``(N, n_agents)`` of the phase's actual steps, linearised (see the module docstring).

    :param actor: the actor module
    :param record: the recorded phase (``old_params``, ``preconditioner`` keyed ``actor.<name>``)
    :param direction: ``d``, keyed ``actor.<name>``
    """
    precondition = record.preconditioner or {}
    old_actor = {name.removeprefix("actor."): record.old_params[name] for name in record.actor_names}
    tangent = {name.removeprefix("actor."): direction[name] * precondition.get(name, 1.0) for name in record.actor_names}
    c = _log_prob_jvp(actor, old_actor, tangent, record.observations, record.actions)  # (N, A)
    if record.normalized:
        c = c - c.mean()  # the advantage's normalisation centres it
    T, n_envs = record.next_non_terminal.shape[:2]
    spread = gae_operator_transpose(c.reshape(T, n_envs, -1), record.next_non_terminal, record.decay).reshape_as(c)
    scale = record.step_size * max(record.n_steps, 1) * record.clip_factor * record.intrinsic_weight / record.advantage_std
    return scale * spread / c.numel()


# --- recording the phase and replaying it ------------------------------------------------------------
class PhaseRecorder:
    """Records a policy phase for the meta step: ``θ_old``, the minibatch order, the clipping factors, and a
    snapshot (parameters and optimizer state) before each of the last ``keep_last`` steps.

    :param params: the parameters of the optimizer's group 0 (actors and critic), by name
    :param optimizer: the optimizer
    :param keep_last: snapshots to keep (0: none; ``None``: every step)
    """

    def __init__(self, params: dict[str, nn.Parameter], optimizer: th.optim.Optimizer, keep_last: int | None):
        self.params, self.optimizer = params, optimizer
        self.snapshots: collections.deque = collections.deque(maxlen=keep_last)
        self.keep = keep_last is None or keep_last > 0
        self.batch_indices: list[th.Tensor] = []
        self.clip_factors: list[float] = []

    def before_step(self, batch_indices: th.Tensor) -> None:
        """Call before each optimizer step (after the gradients were computed)."""
        if self.keep:
            state = {name: {k: (v.clone() if th.is_tensor(v) else v) for k, v in self.optimizer.state[p].items()}
                     for name, p in self.params.items() if p in self.optimizer.state}  # fmt: skip
            self.snapshots.append((len(self.batch_indices), {n: p.detach().clone() for n, p in self.params.items()}, state))
        self.batch_indices.append(batch_indices)

    def clipped(self, total_norm: float, max_norm: float) -> None:
        self.clip_factors.append(min(1.0, max_norm / (total_norm + 1e-6)))


def adam_preconditioner(optimizer: th.optim.Optimizer, params: dict[str, nn.Parameter]) -> Parameters | None:
    """``1/(sqrt(v̂) + ε)`` of an Adam optimizer's current state, by parameter name (``None`` for other optimizers)."""
    if not isinstance(optimizer, th.optim.Adam):
        return None
    group = optimizer.param_groups[0]
    beta2, eps = group["betas"][1], group["eps"]
    out = {}
    for name, p in params.items():
        state = optimizer.state.get(p)
        if not state:
            continue
        step = float(state["step"])
        v_hat = state["exp_avg_sq"] / (1 - beta2**step)
        out[name] = 1.0 / (v_hat.sqrt() + eps)
    return out


def _adam_step(
    params: Parameters, grads: Parameters, state: dict[str, dict], lr: float, betas: tuple[float, float], eps: float
) -> tuple[Parameters, dict[str, dict]]:
    """One Adam step (PyTorch's, no weight decay, no amsgrad) as a differentiable function of the gradients."""
    beta1, beta2 = betas
    new_params, new_state = {}, {}
    for name, p in params.items():
        g = grads[name]
        s = state.get(name) or {"step": 0.0, "exp_avg": th.zeros_like(p), "exp_avg_sq": th.zeros_like(p)}
        step = float(s["step"]) + 1
        m = beta1 * s["exp_avg"] + (1 - beta1) * g
        v = beta2 * s["exp_avg_sq"] + (1 - beta2) * g * g
        # PyTorch: sqrt(v) / sqrt(bias_correction2) + eps; the 1e-30 keeps sqrt's derivative finite where v = 0
        denom = (v / (1 - beta2**step) + 1e-30).sqrt() + eps
        new_params[name] = p - (lr / (1 - beta1**step)) * m / denom
        new_state[name] = {"step": step, "exp_avg": m, "exp_avg_sq": v}
    return new_params, new_state


def functional_step(
    optimizer: th.optim.Optimizer,
) -> Callable[[Parameters, Parameters, dict[str, dict], float], tuple[Parameters, dict[str, dict]]]:
    """The differentiable form of ``optimizer``'s step (group 0's settings): Adam, or SGD without momentum.

    :raises ValueError: for other optimizers (and Adam / SGD settings the replay does not follow)
    """
    group = optimizer.param_groups[0]
    if isinstance(optimizer, th.optim.Adam) and not group.get("amsgrad") and not group.get("weight_decay"):
        betas, eps = group["betas"], group["eps"]
        return lambda params, grads, state, lr: _adam_step(params, grads, state, lr, betas, eps)
    if isinstance(optimizer, th.optim.SGD) and not group.get("momentum") and not group.get("weight_decay"):
        return lambda params, grads, state, lr: ({n: p - lr * grads[n] for n, p in params.items()}, state)
    raise ValueError(
        f"A replay of the policy phase follows Adam (no amsgrad, no weight decay) or plain SGD; the policy's optimizer is "
        f"{type(optimizer).__name__} with { ({k: v for k, v in group.items() if k != 'params'}) }: use another meta_gradient."
    )


class _Call(nn.Module):
    """Calls ``fn`` with ``module``'s parameters replaced (through ``functional_call``)."""

    def __init__(self, module: nn.Module, fn: Callable[..., th.Tensor]):
        super().__init__()
        self.module, self.fn = module, fn

    def forward(self, *args: Any) -> th.Tensor:
        return self.fn(*args)


def replay_policy_phase(
    policy: nn.Module,
    start_params: Parameters,
    start_state: dict[str, dict],
    batches: Sequence[th.Tensor],
    minibatch_loss: Callable[[th.Tensor], th.Tensor],
    step: Callable[[Parameters, Parameters, dict[str, dict], float], tuple[Parameters, dict[str, dict]]],
    lr: float,
    max_grad_norm: float,
) -> Parameters:
    """The policy phase's parameters after ``batches`` replayed from ``start_params`` (and Adam state), as a
    differentiable function of whatever ``minibatch_loss`` depends on (the intrinsic rewards).

    :param policy: the module the parameters belong to (``start_params`` are named relative to it)
    :param start_params: the parameters before the first replayed step (optimizer group 0)
    :param start_state: Adam's state at that point, by parameter name
    :param batches: the minibatch index tensors, in order
    :param minibatch_loss: the phase's loss of a minibatch (its indices), evaluated with ``policy``'s modules
    :param step: the optimizer's differentiable step (:func:`functional_step`)
    :param lr: learning rate; ``max_grad_norm``: the clipping of each step
    """
    caller = _Call(policy, minibatch_loss)
    params = {n: v if v.requires_grad else v.detach().clone().requires_grad_(True) for n, v in start_params.items()}
    state = start_state
    names = list(params)
    for indices in batches:
        loss = functional_call(caller, {f"module.{n}": v for n, v in params.items()}, (indices,), strict=False)
        raw_grads = th.autograd.grad(loss, [params[n] for n in names], create_graph=True, allow_unused=True)
        grads = [th.zeros_like(params[n]) if g is None else g for n, g in zip(names, raw_grads)]
        total_norm = th.linalg.vector_norm(th.stack([th.linalg.vector_norm(g) for g in grads]))
        factor = th.clamp(max_grad_norm / (total_norm + 1e-6), max=1.0)
        params, state = step(params, {n: g * factor for n, g in zip(names, grads)}, state, lr)
    return params


def to_double(state: dict[str, dict]) -> dict[str, dict]:
    """An optimizer state in float64 (for the yardstick's replay)."""
    return {
        n: {k: (v.double() if th.is_tensor(v) and v.is_floating_point() else v) for k, v in s.items()}
        for n, s in state.items()
    }


def double_copy(module: ModuleT) -> ModuleT:
    return copy.deepcopy(module).double()


def cosine(a: Sequence[th.Tensor], b: Sequence[th.Tensor]) -> float:
    """Cosine between two gradients given as lists of tensors."""
    flat_a = th.cat([x.reshape(-1).double() for x in a])
    flat_b = th.cat([x.reshape(-1).double() for x in b])
    denom = flat_a.norm() * flat_b.norm()
    return float((flat_a @ flat_b) / denom) if denom > 0 else math.nan


def norm_ratio(a: Sequence[th.Tensor], b: Sequence[th.Tensor]) -> float:
    """``‖a‖ / ‖b‖`` for gradients given as lists of tensors."""
    na = th.cat([x.reshape(-1).double() for x in a]).norm()
    nb = th.cat([x.reshape(-1).double() for x in b]).norm()
    return float(na / nb) if nb > 0 else math.nan
