"""MA3PO: Multi-Agent Proxy Proximal Policy Optimization (Fang 2022) — MAPPO plus learned intrinsic rewards."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, Schedule
from stable_baselines3.common.utils import FloatSchedule, explained_variance
from torch import nn
from torch.func import functional_call

from sb3_ma3po.common.utils import check_bool, check_number, check_positive_integer
from sb3_ma3po.ma3po.buffers import MA3PORolloutBuffer
from sb3_ma3po.ma3po.meta_gradient import (
    META_GRADIENTS,
    PhaseRecorder,
    PolicyPhaseRecord,
    adam_preconditioner,
    double_copy,
    functional_step,
    gae_operator,
    intrinsic_surrogate,
    linear_coefficients,
    ppo_objective_gradient,
    preconditioned_coefficients,
    replay_policy_phase,
    to_double,
)
from sb3_ma3po.ma3po.policies import PROXY_CRITICS, MA3POPolicy, MlpPolicy
from sb3_ma3po.ma3po.type_aliases import MA3PORolloutBufferSamples
from sb3_ma3po.mappo.buffers import MAPPORolloutBuffer
from sb3_ma3po.mappo.mappo import MAPPO, clipped_surrogate, value_loss
from sb3_ma3po.mappo.policies import MAPPOPolicy

SelfMA3PO = TypeVar("SelfMA3PO", bound="MA3PO")
INTRINSIC_SCALES = ("reward_std", "advantage_std", "none")
PROXY_VALUE_ROWS = 1 << 16  # agent samples per forward when the proxy values of a rollout are computed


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
    :param intrinsic_coef: λ of eq. 3.2, the intrinsic reward's weight in the proxy reward ``r + w·r_in``; with
        ``intrinsic_scale="reward_std"`` it is relative, ``w = λ · std(r)`` (running std of the team reward), so
        ``λ`` says how large the intrinsic reward may be against the task's own (default 0.1)
    :param intrinsic_lr: β, learning rate of ``η`` (float or schedule; 1e-3, the thesis')
    :param intrinsic_scale: ``"reward_std"`` (default, ``λ`` relative to the team reward), ``"advantage_std"`` (``λ``
        relative to MAPPO's advantage: ``w = λ · std(Â) / std(Â^in)`` over each rollout, so ``λ`` is the intrinsic
        reward's share of the actors' advantage, ``train/intrinsic_advantage_share``; the centralised proxy critic
        only) or ``"none"`` (``w = λ``, the thesis' reading)
    :param proxy_critic: ``"centralized"`` (default: ``V + w·U`` on the agent-specific state, so ``λ = 0`` is MAPPO) or
        ``"local"`` (the thesis' ``V^proxy(z^a)``), see :class:`~sb3_ma3po.ma3po.policies.MA3POPolicy`
    :param meta_gradient: the estimator of ``∂J^PPO/∂r_in`` (``docs/algorithm.md``, §Estimators): ``"linear"`` (the
        thesis' one SGD step), ``"preconditioned"`` (the phase's Adam steps, linearised) or ``"unrolled"``
        (differentiation through the phase's last ``meta_unroll_steps`` minibatch steps)
    :param meta_unroll_steps: ``K`` of ``"unrolled"``
    :param meta_samples: ``"importance"`` (default): the meta step reuses this iteration's rollout with
        the importance ratio ``π_θupd/π_θold``; ``"fresh"``: it waits for the next rollout, which ``θ_upd``
        collected, and differentiates the stored record of this iteration (Algorithm 1's two variants)
    :param fixed_intrinsic_reward: ``None`` (default) learns ``η``; a number makes ``r_in`` that constant for every
        agent and step, with ``η`` left untrained (no meta step): a constant per-step bonus weighted as a learned
        ``r_in`` would be — the control that tells what ``η`` learned from a plain survival bonus
    :param center_intrinsic_reward: subtract the rollout's mean ``r_in`` (over all its steps and agents) before the
        proxy reward, so ``η`` can only shape — reward some steps against others — not pay a bonus; the meta step
        differentiates through the centring (default ``False``)
    :param intrinsic_reward_offset: a constant ``c`` added to every learned ``r_in`` (after any centring):
        ``r_in = c + η(z, u)``, a fixed per-step bonus with ``η`` learned on top of it (default 0). With
        ``center_intrinsic_reward`` it splits the two parts: the bonus is ``c``, ``η`` only shapes
    :param intrinsic_offset_lr: ``None`` (default) keeps ``c`` fixed; a number *learns* it, from
        ``intrinsic_reward_offset``, by the same meta-gradient as ``η`` (``∂J/∂c = Σ g``, the sum of the
        sensitivities before any centring) with ``η``'s optimizer at this learning rate: a learned survival bonus
        that can move faster than ``η``'s output, whose state-dependent part keeps ``intrinsic_lr``. Its value is
        ``policy.intrinsic_offset`` and is logged as ``train/intrinsic_offset``
    :param meta_gae_lambda: λ of the extrinsic GAE in the meta step's ``J^PPO`` (``None``, the default: ``gae_lambda``,
        MAPPO's advantage); 1 judges ``r_in`` by the discounted team rewards that followed, to the rollout's end,
        rather than by the critic's estimate of them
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
    value_keys: ClassVar[tuple[str, ...]] = ("value", "proxy_value")

    def __init__(
        self,
        policy: str | type[MA3POPolicy],
        env: GymEnv | str,
        intrinsic_coef: float = 0.1,
        intrinsic_lr: float | Schedule = 1e-3,
        intrinsic_scale: str = "reward_std",
        proxy_critic: str = "centralized",
        meta_gradient: str = "preconditioned",
        meta_unroll_steps: int = 16,
        meta_samples: str = "importance",
        fixed_intrinsic_reward: float | None = None,
        center_intrinsic_reward: bool = False,
        intrinsic_reward_offset: float = 0.0,
        meta_gae_lambda: float | None = None,
        intrinsic_offset_lr: float | None = None,
        _init_setup_model: bool = True,
        **kwargs: Any,
    ):
        super().__init__(policy, env, _init_setup_model=False, **kwargs)
        self.intrinsic_coef, self.intrinsic_lr, self.meta_unroll_steps = intrinsic_coef, intrinsic_lr, meta_unroll_steps
        self.meta_samples, self.meta_gradient, self.intrinsic_scale = meta_samples, meta_gradient, intrinsic_scale
        self.proxy_critic, self.fixed_intrinsic_reward = proxy_critic, fixed_intrinsic_reward
        self.center_intrinsic_reward, self.intrinsic_reward_offset = center_intrinsic_reward, intrinsic_reward_offset
        self.meta_gae_lambda, self.intrinsic_offset_lr = meta_gae_lambda, intrinsic_offset_lr
        # this iteration's policy phase, waiting for its meta step (saved with the model); the phase being recorded
        self._pending_record: PolicyPhaseRecord | None = None
        self._recorder: PhaseRecorder | None = None
        self.record_full_phase = False  # keep a snapshot before every step (for scripts/meta_gradient_fidelity.py)
        if _init_setup_model:
            self._setup_model()
            self._check_batch_fits_rollout()

    # --- setup ------------------------------------------------------------------------------------
    def _check_arguments(self) -> None:
        super()._check_arguments()
        for name, allowed in (
            ("meta_samples", ("importance", "fresh")),
            ("meta_gradient", META_GRADIENTS),
            ("intrinsic_scale", INTRINSIC_SCALES),
            ("proxy_critic", PROXY_CRITICS),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}.")
        if self.intrinsic_scale == "advantage_std" and self.proxy_critic != "centralized":
            raise ValueError(
                f"intrinsic_scale='advantage_std' needs proxy_critic='centralized', got {self.proxy_critic!r}: the local "
                "proxy critic's advantage does not split into MAPPO's and an intrinsic one."
            )
        self.meta_unroll_steps = check_positive_integer("meta_unroll_steps", self.meta_unroll_steps)
        self.intrinsic_coef = check_number("intrinsic_coef (lambda)", self.intrinsic_coef, 0)
        self.intrinsic_lr = check_number("intrinsic_lr", self.intrinsic_lr, 0, open_low=True, schedule=True)
        self.fixed_intrinsic_reward = check_number("fixed_intrinsic_reward", self.fixed_intrinsic_reward, none=True)
        self.center_intrinsic_reward = check_bool("center_intrinsic_reward", self.center_intrinsic_reward)
        if self.center_intrinsic_reward and self.fixed_intrinsic_reward is not None:
            raise ValueError(
                "center_intrinsic_reward=True with a fixed_intrinsic_reward: a centred constant is 0 (MA3PO with "
                "r_in = 0); use one or the other."
            )
        self.intrinsic_reward_offset = check_number("intrinsic_reward_offset", self.intrinsic_reward_offset)
        if self.intrinsic_reward_offset != 0 and self.fixed_intrinsic_reward is not None:
            raise ValueError(
                f"intrinsic_reward_offset={self.intrinsic_reward_offset} with fixed_intrinsic_reward="
                f"{self.fixed_intrinsic_reward}: the offset is added to a learned r_in; for a constant r_in set "
                "fixed_intrinsic_reward alone."
            )
        self.meta_gae_lambda = check_number("meta_gae_lambda", self.meta_gae_lambda, 0, 1, none=True)
        self.intrinsic_offset_lr = check_number("intrinsic_offset_lr", self.intrinsic_offset_lr, 0, open_low=True, none=True)
        if self.intrinsic_offset_lr is not None and self.fixed_intrinsic_reward is not None:
            raise ValueError(
                f"intrinsic_offset_lr={self.intrinsic_offset_lr} with fixed_intrinsic_reward={self.fixed_intrinsic_reward}: "
                "a constant r_in takes no meta step, so nothing would learn the offset."
            )

    def _setup_model(self) -> None:
        super()._setup_model()  # checks the arguments first
        assert self.policy.intrinsic_lr_schedule is not None  # the policy gets it from _team_policy_kwargs
        self.intrinsic_lr_schedule = self.policy.intrinsic_lr_schedule

    def _rollout_buffer_kwargs(self) -> dict[str, Any]:
        return {**super()._rollout_buffer_kwargs(), "proxy_critic": self.proxy_critic}

    def _team_policy_kwargs(self) -> dict[str, Any]:
        return {
            **super()._team_policy_kwargs(),
            "intrinsic_lr_schedule": FloatSchedule(self.intrinsic_lr),
            "proxy_critic": self.proxy_critic,
            "intrinsic_offset_lr": self.intrinsic_offset_lr,
            "intrinsic_offset_init": self.intrinsic_reward_offset,
        }

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts, variables = super()._get_torch_save_params()
        return [*state_dicts, "policy.intrinsic_optimizer"], variables

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_recorder", "_proxy_value_losses"]

    # --- rollouts: the proxy critic's values too (and its time-limit bootstrap, by MAPPO's mechanism) ----------
    def _rollout_values(self, obs: th.Tensor, states: th.Tensor) -> dict[str, th.Tensor]:
        return {**super()._rollout_values(obs, states), "proxy_value": self.policy.predict_proxy_values(states, obs)}

    def _step_values(self, obs: th.Tensor, states: th.Tensor) -> dict[str, th.Tensor]:
        """Only the centralised critic's: the proxy critic's come after the rollout, for all its steps at once."""
        return super()._rollout_values(obs, states)

    def _after_rollout(self, rollout_buffer: MAPPORolloutBuffer) -> None:
        """The proxy critic's values of every stored step, in a few large forwards instead of one per step (the
        network does not change during the rollout; with ``normalize_state`` they see the statistics of the whole
        rollout, as ``U`` does when it is trained on them)."""
        assert isinstance(rollout_buffer, MA3PORolloutBuffer)
        chunk = max(1, PROXY_VALUE_ROWS // (rollout_buffer.n_envs * rollout_buffer.n_agents))  # steps per forward
        with th.inference_mode():
            for start in range(0, rollout_buffer.buffer_size, chunk):
                steps = slice(start, start + chunk)
                states = th.as_tensor(rollout_buffer.states[steps], device=self.device)
                obs = th.as_tensor(rollout_buffer.observations[steps], device=self.device)
                rollout_buffer.proxy_values[steps] = self.policy.predict_proxy_values(states, obs).cpu().numpy()

    # --- training: the hooks of MAPPO's train() -----------------------------------------------------
    def intrinsic_weight(self) -> float:
        """``w``, the intrinsic reward's weight in the proxy reward: ``λ``, times the team reward's running std if
        ``λ`` is relative to it (for ``intrinsic_scale="advantage_std"`` see :meth:`_advantage_relative_weight`)."""
        if self.intrinsic_scale == "none":
            return float(self.intrinsic_coef)
        return float(self.intrinsic_coef * th.sqrt(self.policy.reward_stats.var).item())

    def _advantage_relative_weight(self, intrinsic_advantages: np.ndarray) -> float:
        """``w = λ · std(Â) / std(Â^in)`` of this rollout (``Â^in``: ``intrinsic_advantages``), the weight that makes
        the intrinsic part of the actors' advantage ``λ`` times MAPPO's (0 if ``Â^in`` does not vary). The meta step
        takes ``w`` as a constant, as it takes the team reward's running std."""
        spread = intrinsic_advantages.std(dtype=np.float64)
        extrinsic_spread = self.rollout_buffer.advantages.std(dtype=np.float64)
        return float(self.intrinsic_coef * extrinsic_spread / spread) if spread > 0 else 0.0

    def intrinsic_offset(self) -> float:
        """``c``, the constant added to every learned ``r_in``: the learned offset if ``intrinsic_offset_lr`` is set,
        else ``intrinsic_reward_offset``."""
        offset = self.policy.intrinsic_offset
        return self.intrinsic_reward_offset if offset is None else float(offset.item())

    def intrinsic_rewards(self, observations: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``η(z, u)`` of agent samples ``(..., n_agents)``, or the constant ``fixed_intrinsic_reward``: the actors'
        ``r_in`` before any centring and the offset ``c`` (:meth:`intrinsic_offset`)."""
        if self.fixed_intrinsic_reward is None:
            return self.policy.intrinsic_reward(observations, actions)
        return th.full(observations.shape[:-1], self.fixed_intrinsic_reward, dtype=th.float32, device=observations.device)

    def _before_policy_phase(self) -> None:
        """The meta step of the ``"fresh"`` variant (on the rollout ``θ_upd`` collected), then ``r_in``, the proxy
        advantage (eq. 3.2), and the recorder of the phase the meta step differentiates."""
        policy, buffer = self.policy, self.rollout_buffer
        intrinsic_lr = self.intrinsic_lr_schedule(self._current_progress_remaining)
        policy.intrinsic_optimizer.param_groups[0]["lr"] = intrinsic_lr  # η's group; a learned offset keeps its own
        self.logger.record("train/intrinsic_lr", intrinsic_lr)
        if self.meta_samples == "fresh":
            self._meta_step()
        policy.reward_stats.update(th.as_tensor(buffer.rewards, device=self.device))
        with th.no_grad():
            observations = th.as_tensor(buffer.observations, device=self.device)
            actions = th.as_tensor(buffer.actions, device=self.device)
            intrinsic_rewards = self.intrinsic_rewards(observations, actions).cpu().numpy()
        output_mean = float(intrinsic_rewards.mean())  # η's, before any centring
        if self.center_intrinsic_reward:
            intrinsic_rewards = intrinsic_rewards - intrinsic_rewards.mean(dtype=np.float64).astype(np.float32)
        offset = self.intrinsic_offset()  # constant over the rollout: ∂r_in/∂η is η's, ∂r_in/∂c is 1
        if offset:
            intrinsic_rewards = intrinsic_rewards + np.float32(offset)
        if policy.intrinsic_offset is not None:
            self.logger.record("train/intrinsic_offset", offset)
        relative_to_advantage = self.intrinsic_scale == "advantage_std"
        buffer.compute_proxy_returns_and_advantage(
            intrinsic_rewards, self._advantage_relative_weight if relative_to_advantage else self.intrinsic_weight()
        )
        weight = buffer.intrinsic_weight
        team_std = float(buffer.rewards.std())
        self.logger.record("train/intrinsic_reward_mean", output_mean)
        intrinsic_std = float(intrinsic_rewards.std(dtype=np.float64))  # exactly 0 for a constant r_in
        self.logger.record("train/intrinsic_reward_std", intrinsic_std)
        self.logger.record("train/intrinsic_weight", weight)
        # undefined for a rollout whose team reward is constant (e.g. all zero, predator-prey's early rollouts):
        # NaN rather than a ratio to 1e-8
        share = weight * intrinsic_std / team_std if team_std > 0 else float("nan")
        self.logger.record("train/intrinsic_reward_share", share)
        proxy, extrinsic = buffer.proxy_advantages.ravel(), buffer.advantages.ravel()
        if proxy.std() > 0 and extrinsic.std() > 0:
            self.logger.record("train/proxy_extrinsic_adv_corr", float(np.corrcoef(proxy, extrinsic)[0, 1]))
        if extrinsic.std() > 0:  # what the actors' advantage adds to MAPPO's, in units of MAPPO's: the share that acts
            added = (proxy.astype(np.float64) - extrinsic).std()
            self.logger.record("train/intrinsic_advantage_share", float(added / extrinsic.std(dtype=np.float64)))
        if self.fixed_intrinsic_reward is not None:  # a constant r_in takes no meta step: no snapshots for one
            keep: int | None = 0
        else:
            keep = None if self.record_full_phase else (self.meta_unroll_steps if self.meta_gradient == "unrolled" else 0)
        self._recorder = PhaseRecorder(self._phase_parameters(), policy.optimizer, keep_last=keep)
        self._old_params = {name: p.detach().clone() for name, p in self._phase_parameters().items()}
        self._proxy_value_losses: list[th.Tensor] = []

    def _phase_parameters(self) -> dict[str, nn.Parameter]:
        """The parameters of the policy optimizer's group 0 (actors, critic, and the local proxy critic), by name."""
        group = {id(p) for p in self.policy.clip_groups[0]}
        return {name: p for name, p in self.policy.named_parameters() if id(p) in group}

    def _actor_advantages(self, batch: MA3PORolloutBufferSamples) -> th.Tensor:
        """The actors follow the proxy advantage (eq. 4.2)."""
        return batch.proxy_advantages

    def _extra_loss(self, policy: MAPPOPolicy, batch: MA3PORolloutBufferSamples, clip_range_vf: float | None) -> th.Tensor:
        """The proxy critic's regression (onto the intrinsic returns, or the proxy returns for the local one)."""
        assert isinstance(policy, MA3POPolicy)  # the model's policy, or a float64 copy of it (a replay)
        proxy_values = policy.predict_proxy_values(batch.states, batch.observations)
        loss = value_loss(proxy_values, batch.old_proxy_values, batch.proxy_returns, clip_range_vf)
        if self._recorder is not None:  # the policy phase itself, not a replay of it: logged, without a sync
            self._proxy_value_losses.append(loss.detach())
        return self.vf_coef * loss

    def _before_optimizer_step(self, indices: th.Tensor, grad_norms: list[th.Tensor]) -> None:
        assert self._recorder is not None
        self._recorder.before_step(indices)
        self._recorder.clipped(float(grad_norms[0]), self.max_grad_norm)

    def _after_policy_phase(self) -> None:
        """Record this iteration's policy phase; the ``"importance"`` variant takes its meta step now."""
        buffer, recorder = self.rollout_buffer, self._recorder
        assert recorder is not None
        self._recorder = None
        # the meta step's record; a constant r_in takes no meta step, so it has none
        self._pending_record = self._phase_record(recorder) if self.fixed_intrinsic_reward is None else None
        if self._proxy_value_losses:
            self.logger.record("train/proxy_value_loss", th.stack(self._proxy_value_losses).mean().item())
        if self.meta_samples == "importance":
            self._meta_step()
        self.logger.record(
            "train/proxy_explained_variance", explained_variance(buffer.proxy_values.ravel(), buffer.proxy_returns.ravel())
        )

    def _phase_record(self, recorder: PhaseRecorder) -> PolicyPhaseRecord:
        """What the meta step needs of the policy phase just run: its start, steps and samples."""
        buffer = self.rollout_buffer
        flat = buffer.flat_tensors()
        actor_names = [f"actor.{name}" for name, _ in self.policy.actor.named_parameters()]
        preconditioner = adam_preconditioner(self.policy.optimizer, self._phase_parameters())
        data = {**flat, **{k: th.as_tensor(v, device=self.device) for k, v in buffer.replay_arrays().items()}}
        return PolicyPhaseRecord(
            old_params=self._old_params,
            actor_names=actor_names,
            observations=flat["observations"],
            actions=flat["actions"],
            next_non_terminal=th.as_tensor(buffer.next_non_terminal(), device=self.device),
            decay=self.gamma * self.gae_lambda,
            intrinsic_weight=buffer.intrinsic_weight,
            proxy_returns_weight=buffer.proxy_returns_weight,
            step_size=self._policy_learning_rate(),
            n_steps=len(recorder.batch_indices),
            clip_factor=float(np.mean(recorder.clip_factors)) if recorder.clip_factors else 1.0,
            preconditioner=preconditioner,
            advantage_std=float(buffer.proxy_advantages.std()) if self.normalize_advantage else 1.0,
            normalized=self.normalize_advantage,
            snapshots=list(recorder.snapshots),
            batch_indices=recorder.batch_indices,
            data=data if (recorder.keep or self.record_full_phase) else {},
        )

    # --- the meta step ------------------------------------------------------------------------------
    def _extrinsic_advantages(self, flat: dict[str, th.Tensor]) -> th.Tensor:
        """``Â^ex`` per agent sample ``(N, n_agents)`` — MAPPO's, or with ``meta_gae_lambda`` the same critic's GAE
        at that λ — normalised over the batch's agent samples if ``normalize_advantage`` (as the policy phase
        normalises its minibatches)."""
        if self.meta_gae_lambda is None:
            advantages = flat["advantages"]
        else:
            advantages = self.rollout_buffer.to_torch(self.rollout_buffer.extrinsic_advantages(self.meta_gae_lambda))
            advantages = advantages.reshape(flat["advantages"].shape)
        if self.normalize_advantage and advantages.numel() > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        return advantages

    def intrinsic_sensitivity(self, record: PolicyPhaseRecord, estimator: str | None = None, **replay: Any) -> th.Tensor:
        """``g = ∂J^PPO/∂r_in`` ``(N, n_agents)`` of a recorded phase, by ``estimator`` (default: ``meta_gradient``);
        ``J^PPO`` is taken on the current rollout at the actor's current parameters (§Meta samples).

        :param replay: for ``"unrolled"``: ``steps`` (how many of the last steps to replay, default all kept) and
            ``double`` (replay in float64)
        """
        estimator = estimator or self.meta_gradient
        flat = self.rollout_buffer.flat_tensors()
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        if estimator == "unrolled":
            return self._unrolled_sensitivity(record, flat, clip_range, **replay)
        _, direction = ppo_objective_gradient(
            self.policy.actor,
            flat["observations"],
            flat["actions"],
            flat["old_log_prob"],
            self._extrinsic_advantages(flat),
            clip_range,
        )
        if estimator == "linear":
            old_actor = {name.removeprefix("actor."): record.old_params[name] for name in record.actor_names}
            c = linear_coefficients(
                self.policy.actor, old_actor, direction, record.observations, record.actions, record.step_size,
                record.intrinsic_weight,
            )  # fmt: skip
            return c / c.numel()
        return preconditioned_coefficients(self.policy.actor, record, {f"actor.{n}": v for n, v in direction.items()})

    def _unrolled_sensitivity(
        self,
        record: PolicyPhaseRecord,
        flat: dict[str, th.Tensor],
        clip_range: float,
        steps: int | None = None,
        double: bool = False,
    ) -> th.Tensor:
        """Differentiate ``J^PPO(θ_T)`` through the replay of the phase's last ``steps`` minibatch steps."""
        if not record.snapshots:
            raise ValueError("The phase was recorded without snapshots; use meta_gradient='unrolled' or record_full_phase.")
        policy = double_copy(self.policy) if double else self.policy
        cast = (lambda x: x.double() if x.is_floating_point() else x) if double else (lambda x: x)
        first = 0 if steps is None else max(len(record.snapshots) - steps, 0)
        step, start_params, start_state = record.snapshots[first]
        start = {name: cast(value) for name, value in start_params.items()}
        state = to_double(start_state) if double else start_state
        data = {name: cast(value) for name, value in record.data.items()}
        T, n_envs = record.next_non_terminal.shape[:2]
        r_in = data["intrinsic_rewards"].detach().clone().requires_grad_(True)
        spread = gae_operator(r_in.reshape(T, n_envs, -1), cast(record.next_non_terminal), record.decay).reshape_as(r_in)
        replace = {
            "proxy_advantages": data["proxy_base_advantages"] + record.intrinsic_weight * spread,
            "proxy_returns": data["proxy_base_returns"] + record.proxy_returns_weight * spread,
        }
        fields = self.rollout_buffer.samples_class._fields
        clip_range_vf = self.clip_range_vf(self._current_progress_remaining) if self.clip_range_vf is not None else None  # type: ignore[operator]

        def minibatch_loss(indices: th.Tensor) -> th.Tensor:
            batch = self.rollout_buffer.samples_class(*((replace[f] if f in replace else data[f])[indices] for f in fields))
            return self._minibatch_loss(policy, batch, clip_range, clip_range_vf)[0]

        end = replay_policy_phase(
            policy, start, state, record.batch_indices[step:], minibatch_loss, functional_step(self.policy.optimizer),
            lr=record.step_size, max_grad_norm=self.max_grad_norm,
        )  # fmt: skip
        actor_end = {name.removeprefix("actor."): end[name] for name in record.actor_names}
        log_prob = functional_call(policy.actor, actor_end, (cast(flat["observations"]), cast(flat["actions"])))
        objective = clipped_surrogate(log_prob, cast(flat["old_log_prob"]), cast(self._extrinsic_advantages(flat)), clip_range)
        (sensitivity,) = th.autograd.grad(objective, r_in)
        return sensitivity.to(dtype=th.float32)

    def _meta_step(self) -> None:
        """Step ``η`` along ``∇_η J^PPO = Σ g ∇_η r_in`` (§Meta-gradient) for the pending record, if any."""
        record, self._pending_record = self._pending_record, None
        if record is None:
            return
        policy = self.policy
        sensitivity = self.intrinsic_sensitivity(record)  # ∂J/∂r_in of the phase's r_in
        # ∂J/∂c of a constant c added to every r_in (over M, as the g_i are): which way the meta step would move a bonus
        coef_mean = sensitivity.mean()
        self.logger.record("train/meta_coef_mean", coef_mean.item())
        if self.center_intrinsic_reward:  # that r_in is η's output less its mean: ∂J/∂η-output = g − mean(g)
            sensitivity = sensitivity - coef_mean
        intrinsic_rewards = policy.intrinsic_reward(record.observations, record.actions)
        policy.intrinsic_optimizer.zero_grad()
        objective = intrinsic_surrogate(sensitivity * sensitivity.numel(), intrinsic_rewards)
        if policy.intrinsic_offset is not None:  # ∂J/∂c = Σ g, on the same scale as η's Σ g ∇_η r_in
            objective = objective + coef_mean.detach() * sensitivity.numel() * policy.intrinsic_offset
        (-objective).backward()
        grads = [p.grad for p in policy.intrinsic_reward.parameters() if p.grad is not None]
        self.logger.record("train/meta_grad_norm", th.linalg.vector_norm(th.stack([g.norm() for g in grads])).item())
        policy.intrinsic_optimizer.step()
