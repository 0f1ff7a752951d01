"""MA3PO: Multi-Agent Proxy Proximal Policy Optimization (Fang 2022) — MAPPO plus learned intrinsic rewards."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import FloatSchedule, explained_variance, update_learning_rate

from sb3_ma3po.ma3po.buffers import MA3PORolloutBuffer
from sb3_ma3po.ma3po.meta_gradient import (
    Linearization,
    intrinsic_surrogate,
    meta_coefficients,
    ppo_objective_gradient,
)
from sb3_ma3po.ma3po.policies import MA3POPolicy, MlpPolicy
from sb3_ma3po.ma3po.type_aliases import MA3PORolloutBufferSamples
from sb3_ma3po.mappo.mappo import MAPPO, value_loss

SelfMA3PO = TypeVar("SelfMA3PO", bound="MA3PO")


class MA3PO(MAPPO):
    """Multi-Agent Proxy Proximal Policy Optimization (MA3PO).

    Paper: "Meta Proximal Policy Optimization for Cooperative Multi-Agent Continuous Control",
    Boli Fang, M.Sc. thesis, Indiana University, 2022; what is implemented, and where it departs from the
    thesis, is ``docs/algorithm.md``. :class:`~sb3_ma3po.MAPPO` (decentralised actors, a centralised critic
    ``V_ϕ(s)``) plus, for each agent, an intrinsic reward ``r_in = η(z^a, u^a)`` and a proxy critic
    ``V^proxy(z^a)``. One iteration (§One iteration):

    1. roll out, storing both critics' values; 2. ``r_in`` and the proxy reward ``r + λ r_in`` (eq. 3.2) and
    the proxy GAE per agent; 3. MAPPO's PPO epochs, the actors trained on the *proxy* advantage (eq. 4.2,
    4.4), both critics regressed; 4. one meta step on ``η``: the gradient of ``J^PPO`` (extrinsic advantage) at
    the updated policy, chained through the linearised policy step by one Jacobian-vector product
    (eq. 4.5-4.7, :mod:`sb3_ma3po.ma3po.meta_gradient`).

    Counting as in MAPPO: every step counter and ``batch_size`` count joint env steps / transitions.

    :param policy: the policy model (``"MlpPolicy"``)
    :param env: a :class:`~sb3_ma3po.MultiAgentVecEnv` (possibly in ``VecNormalize``) or a registered env id
    :param intrinsic_coef: λ of eq. 3.2, weight of the intrinsic reward in the proxy reward (1e-2)
    :param intrinsic_lr: β, learning rate of ``η`` (float or schedule; 1e-3)
    :param meta_samples: ``"importance"`` (default): the meta step reuses this iteration's rollout with
        the importance ratio ``π_θupd/π_θold``; ``"fresh"``: it waits for the next rollout, which ``θ_upd``
        collected, and differentiates the stored linearisation of this iteration (Algorithm 1's two variants)
    :param _init_setup_model: whether to build the networks at creation
    :param kwargs: MAPPO's arguments (every one of SB3 PPO's, same names and defaults, and
        ``share_parameters``): see :class:`~sb3_ma3po.MAPPO`. Here ``learning_rate`` (α) trains the actors and
        both critics, ``gae_lambda``, ``vf_coef`` and ``clip_range_vf`` apply to both critics, ``clip_range`` is
        also the ε of ``J^PPO`` in the meta step, ``normalize_advantage`` normalises the meta step's advantage
        too (over the batch), ``policy_kwargs`` go to :class:`~sb3_ma3po.ma3po.policies.MA3POPolicy` and
        ``share_parameters`` applies to the actors, the proxy critics and ``η``
    """

    policy: MA3POPolicy
    rollout_buffer: MA3PORolloutBuffer
    # MAPPO's defaults, with MA3PO's policy and buffer
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    default_rollout_buffer_class: ClassVar[type[MA3PORolloutBuffer]] = MA3PORolloutBuffer

    def __init__(
        self,
        policy: str | type[MA3POPolicy],
        env: GymEnv | str,
        intrinsic_coef: float = 1e-2,
        intrinsic_lr: float | Schedule = 1e-3,
        meta_samples: str = "importance",
        _init_setup_model: bool = True,
        **kwargs: Any,
    ):
        if meta_samples not in ("importance", "fresh"):
            raise ValueError(f"meta_samples must be 'importance' or 'fresh', got {meta_samples!r}.")
        super().__init__(policy, env, _init_setup_model=False, **kwargs)
        self.intrinsic_coef = intrinsic_coef
        self.intrinsic_lr = intrinsic_lr
        self.meta_samples = meta_samples
        # the linearised step of this iteration, waiting for its meta step (saved with the model)
        self._pending_linearization: Linearization | None = None
        if _init_setup_model:
            self._setup_model()

    # --- setup ------------------------------------------------------------------------------------
    def _setup_model(self) -> None:
        self.intrinsic_lr_schedule = FloatSchedule(self.intrinsic_lr)
        super()._setup_model()

    def _rollout_buffer_kwargs(self) -> dict[str, Any]:
        return {**super()._rollout_buffer_kwargs(), "intrinsic_coef": self.intrinsic_coef}

    def _team_policy_kwargs(self) -> dict[str, Any]:
        return {**super()._team_policy_kwargs(), "intrinsic_lr_schedule": self.intrinsic_lr_schedule}

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "policy.intrinsic_optimizer"], variables

    # --- rollouts: the proxy critics' values too ----------------------------------------------------
    def _rollout_values(self, obs: th.Tensor, states: th.Tensor) -> dict[str, th.Tensor]:
        return {**super()._rollout_values(obs, states), "proxy_value": self.policy.predict_proxy_values(obs)}

    def _time_limit_bootstrap(self, truncated: np.ndarray, infos: list[dict]) -> dict[str, np.ndarray]:
        """MAPPO's, plus ``γ V^proxy(terminal obs)`` of every agent whose episode hit its time limit."""
        bootstrap = super()._time_limit_bootstrap(truncated, infos)
        proxy_bootstrap = np.zeros(truncated.shape, dtype=np.float32)
        copies = np.flatnonzero(truncated.any(axis=1))
        if copies.size:
            A = self.n_agents
            terminal_obs = np.stack([[infos[c * A + k]["terminal_observation"] for k in range(A)] for c in copies])
            with th.inference_mode():
                values = self.policy.predict_proxy_values(th.as_tensor(terminal_obs, dtype=th.float32, device=self.device))
            proxy_bootstrap[copies] = np.where(truncated[copies], self.gamma * values.cpu().numpy(), 0.0)
        return {**bootstrap, "proxy_bootstrap": proxy_bootstrap}

    # --- training: the hooks of MAPPO's train() -----------------------------------------------------
    def _before_policy_phase(self) -> None:
        """The meta step of the ``"fresh"`` variant (on the rollout ``θ_upd`` collected), then ``r_in`` and the
        proxy GAE (eq. 3.2), and ``θ_old`` kept for this iteration's linearisation."""
        policy, buffer = self.policy, self.rollout_buffer
        intrinsic_lr = self.intrinsic_lr_schedule(self._current_progress_remaining)
        update_learning_rate(policy.intrinsic_optimizer, intrinsic_lr)
        self.logger.record("train/intrinsic_lr", intrinsic_lr)
        if self.meta_samples == "fresh":
            self._meta_step()
        with th.no_grad():
            observations = th.as_tensor(buffer.observations, device=self.device)
            actions = th.as_tensor(buffer.actions, device=self.device)
            intrinsic_rewards = policy.intrinsic_reward(observations, actions).cpu().numpy()
        buffer.compute_proxy_returns_and_advantage(intrinsic_rewards)
        self.logger.record("train/intrinsic_reward_mean", float(intrinsic_rewards.mean()))
        self.logger.record("train/intrinsic_reward_std", float(intrinsic_rewards.std()))
        self._old_actor_params = {name: p.detach().clone() for name, p in policy.actor.named_parameters()}
        self._proxy_value_losses: list[th.Tensor] = []

    def _actor_advantages(self, batch: MA3PORolloutBufferSamples) -> th.Tensor:
        """The actors follow the proxy advantage (eq. 4.2)."""
        return batch.proxy_advantages

    def _extra_loss(self, batch: MA3PORolloutBufferSamples, clip_range_vf: float | None) -> th.Tensor:
        """The proxy critics' regression on the proxy returns."""
        loss = value_loss(
            self.policy.predict_proxy_values(batch.observations), batch.old_proxy_values, batch.proxy_returns, clip_range_vf
        )
        self._proxy_value_losses.append(loss.detach())
        return self.vf_coef * loss

    def _after_policy_phase(self) -> None:
        """Linearise this iteration's policy step; the ``"importance"`` variant takes its meta step now."""
        flat = self.rollout_buffer.flat_tensors()
        step_size = self.lr_schedule(self._current_progress_remaining)  # α
        self._pending_linearization = Linearization(self._old_actor_params, flat["observations"], flat["actions"], step_size)
        if self.meta_samples == "importance":
            self._meta_step()
        buffer = self.rollout_buffer
        self.logger.record("train/proxy_value_loss", th.stack(self._proxy_value_losses).mean().item())
        self.logger.record(
            "train/proxy_explained_variance", explained_variance(buffer.proxy_values.ravel(), buffer.proxy_returns.ravel())
        )

    # --- the meta step ------------------------------------------------------------------------------
    def _extrinsic_advantages(self, flat: dict[str, th.Tensor]) -> th.Tensor:
        """``Â^ex`` per agent sample ``(N, n_agents)``, normalised over the batch's agent samples if
        ``normalize_advantage`` (as the policy phase normalises its minibatches)."""
        advantages = flat["advantages"]
        if self.normalize_advantage and advantages.numel() > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        return advantages

    def _meta_step(self) -> None:
        """Step ``η`` along ``∇_η J^PPO`` (§Meta-gradient) for the pending linearisation, if any.

        ``d`` is taken on the current rollout at the actor's current parameters ``θ_upd``: for
        ``"importance"`` that is the rollout ``θ_old`` collected (ratio ``π_θupd/π_θold``), for ``"fresh"`` the
        next one, which ``θ_upd`` collected (ratio 1). It is chained through the linearisation by one JVP;
        ``η`` ascends ``mean c_t r_in,t``.
        """
        linearization, self._pending_linearization = self._pending_linearization, None
        if linearization is None:
            return
        policy = self.policy
        flat = self.rollout_buffer.flat_tensors()
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        _, direction = ppo_objective_gradient(
            policy.actor,
            flat["observations"],
            flat["actions"],
            flat["old_log_prob"],
            self._extrinsic_advantages(flat),
            clip_range,
        )
        coefficients = meta_coefficients(
            policy.actor,
            linearization.old_params,
            direction,
            linearization.observations,
            linearization.actions,
            linearization.step_size,
            self.intrinsic_coef,
        )
        intrinsic_rewards = policy.intrinsic_reward(linearization.observations, linearization.actions)
        policy.intrinsic_optimizer.zero_grad()
        (-intrinsic_surrogate(coefficients, intrinsic_rewards)).backward()
        grads = [p.grad for p in policy.intrinsic_reward.parameters() if p.grad is not None]
        self.logger.record("train/meta_grad_norm", th.linalg.vector_norm(th.stack([g.norm() for g in grads])).item())
        self.logger.record("train/meta_coef_mean", coefficients.mean().item())
        policy.intrinsic_optimizer.step()
