"""MAPPO: Multi-Agent PPO with decentralised actors and a centralised critic on the global state."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar, cast

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, explained_variance, update_learning_rate
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F

from sb3_ma3po.common.base_class import MultiAgentMixin
from sb3_ma3po.common.save_util import SaveLoadMixin
from sb3_ma3po.common.utils import (
    check_bool,
    check_learn_arguments,
    check_number,
    check_positive_integer,
    clip_grad_norms_,
    is_integer,
)
from sb3_ma3po.common.vec_env import find_ma_vec_env
from sb3_ma3po.common.vec_env.indexing import copies_to_rows, first_rows, rows_to_copies
from sb3_ma3po.mappo.buffers import MAPPORolloutBuffer
from sb3_ma3po.mappo.policies import MAPPOPolicy, MlpPolicy

SelfMAPPO = TypeVar("SelfMAPPO", bound="MAPPO")
# How far lr_target_kl may move α from learning_rate's value: down to 1/100, never above it. Measured: with room up
# to 10x, on Hopper 3x1 in HARL's setting α rose from 1e-3 to 2.25e-3 within 40k steps (the early phases' KL is
# under 0.005) and the run learned more slowly (seed 0: 1145 at 300k against 2244 with a constant 1e-3).
LR_FACTOR_RANGE = (0.01, 1.0)


def clipped_surrogate(log_prob: th.Tensor, old_log_prob: th.Tensor, advantages: th.Tensor, clip_range: float) -> th.Tensor:
    """PPO's clipped objective ``mean min(c·A, clip(c, 1 ± ε)·A)`` with ``c = π / π_old`` (thesis eq. 3.1)."""
    ratio = th.exp(log_prob - old_log_prob)
    return th.min(ratio * advantages, th.clamp(ratio, 1 - clip_range, 1 + clip_range) * advantages).mean()


def value_loss(values: th.Tensor, old_values: th.Tensor, returns: th.Tensor, clip_range_vf: float | None) -> th.Tensor:
    """The critic's regression loss, with SB3's optional value clipping around the rollout's values."""
    if clip_range_vf is not None:
        values = old_values + th.clamp(values - old_values, -clip_range_vf, clip_range_vf)
    return F.mse_loss(returns, values)


class MAPPO(MultiAgentMixin, SaveLoadMixin, OnPolicyAlgorithm):  # type: ignore[misc]  # predict: see MultiAgentMixin
    """Multi-Agent PPO (MAPPO).

    Paper: "The Surprising Effectiveness of PPO in Cooperative Multi-Agent Games", Yu et al. 2022.
    Decentralised Gaussian actors ``π_θ(u^a|z^a)`` act on their own observations (one shared network with an
    agent one-hot, or one per agent); a centralised critic ``V_ϕ(s)`` on the global state gives the GAE
    advantage that trains every actor with PPO's clipped objective. It is MA3PO without the intrinsic part
    (``docs/algorithm.md``, §MAPPO and IPPO); :class:`~sb3_ma3po.MA3PO` subclasses it.

    **Counting**: ``total_timesteps``, ``num_timesteps``, ``n_steps`` and ``batch_size`` count *joint*
    environment steps / transitions — one step of one env copy, all agents together — as MARL papers do:
    ``learn(1_000_000)`` samples 10^6 joint steps whatever the number of agents. A rollout holds
    ``n_steps * n_envs`` joint transitions (``n_envs`` env copies); a minibatch of ``batch_size`` of them trains
    the actors on their ``batch_size * n_agents`` agent samples and the critic on their states.

    :param policy: the policy model (``"MlpPolicy"``)
    :param env: a :class:`~sb3_ma3po.MultiAgentVecEnv` (from :func:`~sb3_ma3po.make_ma_vec_env`, possibly in
        ``VecNormalize``) or a registered env id
    :param learning_rate: α, learning rate of actors and critic (float or schedule)
    :param n_steps: steps per env copy per rollout
    :param batch_size: minibatch size, in joint transitions
    :param n_epochs: epochs of the policy phase
    :param gamma: discount factor
    :param gae_lambda: λ of GAE
    :param clip_range: PPO clipping ε (float or schedule)
    :param clip_range_vf: value clipping (``None``: no clipping)
    :param normalize_advantage: normalise the advantages of each minibatch (over its agent samples)
    :param ent_coef: entropy coefficient
    :param vf_coef: value-loss coefficient
    :param max_grad_norm: gradient clipping of the policy phase
    :param use_sde: not supported (must be ``False``; kept for SB3's signature)
    :param sde_sample_freq: unused
    :param rollout_buffer_class: the buffer class, a subclass of the default
        (:class:`~sb3_ma3po.mappo.buffers.MAPPORolloutBuffer`; MA3PO's :class:`~sb3_ma3po.ma3po.buffers.MA3PORolloutBuffer`)
    :param rollout_buffer_kwargs: its extra keyword arguments
    :param target_kl: early stopping of the policy phase at this approximate KL
    :param lr_target_kl: a KL-adaptive step size (``None``, the default: the learning rate is ``learning_rate``'s
        value). After each policy phase α is divided by 1.5 when the phase's approximate KL (``train/approx_kl``)
        passed twice this value and multiplied by 1.5 when it stayed below half of it (the rule of PPO's adaptive
        KL penalty, Schulman et al. 2017, and of rsl_rl's ``schedule="adaptive"``), between 1/100 of
        ``learning_rate``'s value (a schedule's, if it is one) and that value: the rule cuts the step where phases
        overshoot and gives it back when they no longer do; ``train/learning_rate`` logs the α in use
    :param stats_window_size: episodes averaged in ``rollout/ep_rew_mean`` (team returns)
    :param tensorboard_log: tensorboard log folder
    :param policy_kwargs: extra arguments of the policy (see :class:`~sb3_ma3po.mappo.policies.MAPPOPolicy`)
    :param verbose: 0, 1 or 2
    :param seed: random seed (torch, numpy, the env copies)
    :param device: ``"cpu"``, ``"cuda"`` or ``"auto"``
    :param share_parameters: one actor for all agents with an agent one-hot (default, as MAPPO and the
        thesis' ablation 5.1.1) or one per agent (batched, no Python loop over agents)
    :param step_bonus: a constant added to the team reward of every step the algorithm trains on, in its units
        (after ``VecNormalize``'s scaling); the episodes' returns, logged and evaluated, stay the env's. On a task that
        ends when the robot falls (Hopper, Walker2d, Ant) it is a survival bonus, on one without termination it
        changes no action's advantage (default 0: none)
    :param _init_setup_model: whether to build the networks at creation
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    default_rollout_buffer_class: ClassVar[type[MAPPORolloutBuffer]] = MAPPORolloutBuffer
    # the critics whose values the buffer keeps: the keys of _rollout_values (value -> bootstrap at time limits)
    value_keys: ClassVar[tuple[str, ...]] = ("value",)
    # not SB3's ActorCriticPolicy (what OnPolicyAlgorithm declares), a MultiAgentPolicy of its own
    policy: MAPPOPolicy  # type: ignore[assignment]
    rollout_buffer: MAPPORolloutBuffer

    def __init__(
        self,
        policy: str | type[MAPPOPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 3e-4,
        n_steps: int = 2048,
        batch_size: int = 64,
        n_epochs: int = 10,
        gamma: float = 0.99,
        gae_lambda: float = 0.95,
        clip_range: float | Schedule = 0.2,
        clip_range_vf: float | Schedule | None = None,
        normalize_advantage: bool = True,
        ent_coef: float = 0.0,
        vf_coef: float = 0.5,
        max_grad_norm: float = 0.5,
        use_sde: bool = False,
        sde_sample_freq: int = -1,
        rollout_buffer_class: type[MAPPORolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        lr_target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        share_parameters: bool = True,
        step_bonus: float = 0.0,
        _init_setup_model: bool = True,
    ):
        sb3_env, ma_env = self._team_env(env, seed)
        if use_sde:
            raise ValueError(f"{type(self).__name__} does not support gSDE (use_sde=True); its actors are Gaussian.")
        super().__init__(
            policy,  # type: ignore[arg-type]  # a MultiAgentPolicy, not the ActorCriticPolicy SB3 declares
            sb3_env,  # type: ignore[arg-type]  # None (load builds the model without an env): SB3 does not declare it
            learning_rate=learning_rate,
            n_steps=n_steps,
            gamma=gamma,
            gae_lambda=gae_lambda,
            ent_coef=ent_coef,
            vf_coef=vf_coef,
            max_grad_norm=max_grad_norm,
            use_sde=use_sde,
            sde_sample_freq=sde_sample_freq,
            rollout_buffer_class=rollout_buffer_class,
            rollout_buffer_kwargs=rollout_buffer_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            monitor_wrapper=False,
            policy_kwargs=policy_kwargs,
            verbose=verbose,
            device=device,
            seed=seed,
            _init_setup_model=False,
            supported_action_spaces=(spaces.Box,),
        )
        self.batch_size = batch_size
        self.n_epochs = n_epochs
        self.clip_range = clip_range
        self.clip_range_vf = clip_range_vf
        self.normalize_advantage = normalize_advantage
        self.target_kl = target_kl
        self.lr_target_kl = lr_target_kl
        self._lr_factor = 1.0  # α's factor on learning_rate's value: lr_target_kl moves it (saved with the model)
        self.share_parameters = share_parameters
        self.step_bonus = step_bonus
        self._set_team(ma_env)
        if _init_setup_model:
            self._setup_model()
            self._check_batch_fits_rollout()

    # --- setup ------------------------------------------------------------------------------------
    def _check_arguments(self) -> None:
        """Raise a ``ValueError`` naming the first argument SB3's PPO would take and then fail on obscurely, or train
        on silently although it makes no sense. Run by :meth:`_setup_model`, so that what ``load`` overrides
        (``custom_objects``, keyword arguments) is checked too."""
        # Python numbers from here on: numpy scalars would turn the float32 arithmetic that uses them into float64
        self.n_steps = check_positive_integer("n_steps", self.n_steps)
        self.n_epochs = check_positive_integer("n_epochs", self.n_epochs)
        self._stats_window_size = check_positive_integer("stats_window_size", self._stats_window_size)
        least = 2 if self.normalize_advantage else 1
        if not is_integer(self.batch_size) or self.batch_size < least:
            raise ValueError(f"batch_size must be an integer >= {least}, got {self.batch_size!r}.")
        self.batch_size = int(self.batch_size)
        self.gamma = check_number("gamma", self.gamma, 0, 1)
        self.gae_lambda = check_number("gae_lambda", self.gae_lambda, 0, 1)
        self.clip_range = check_number("clip_range", self.clip_range, 0, open_low=True, schedule=True)
        self.clip_range_vf = check_number("clip_range_vf", self.clip_range_vf, 0, open_low=True, schedule=True, none=True)
        self.ent_coef = check_number("ent_coef", self.ent_coef)
        self.vf_coef = check_number("vf_coef", self.vf_coef, 0)
        self.max_grad_norm = check_number("max_grad_norm", self.max_grad_norm, 0, open_low=True, finite=False)
        self.target_kl = check_number("target_kl", self.target_kl, 0, open_low=True, none=True)
        self.lr_target_kl = check_number("lr_target_kl", self.lr_target_kl, 0, open_low=True, none=True)
        self.normalize_advantage = check_bool("normalize_advantage", self.normalize_advantage)
        self.step_bonus = check_number("step_bonus", self.step_bonus)
        default_buffer = self.default_rollout_buffer_class
        if self.rollout_buffer_class is not None and not (
            isinstance(self.rollout_buffer_class, type) and issubclass(self.rollout_buffer_class, default_buffer)
        ):
            raise ValueError(
                f"rollout_buffer_class must be a subclass of {default_buffer.__module__}.{default_buffer.__name__} "
                f"(it keeps the team's states and every critic's values), got {self.rollout_buffer_class!r}."
            )
        # share_parameters: checked by the policy it is passed to (MultiAgentPolicy)

    def _check_batch_fits_rollout(self) -> None:
        """``batch_size`` at most the rollout's joint transitions: checked by the constructor and by :meth:`learn`, not
        by ``load``, so that a model loads onto fewer env copies than it trained on (to evaluate it, as ``enjoy``
        does with one copy), and refuses only to train there."""
        n_copies = None
        if self.n_envs:
            assert self.n_agents is not None  # the team is set with the env
            n_copies = self.n_envs // self.n_agents
        if n_copies and self.batch_size > self.n_steps * n_copies:
            raise ValueError(
                f"batch_size={self.batch_size} is larger than the rollout: n_steps * n_envs = {self.n_steps} * {n_copies} "
                f"= {self.n_steps * n_copies} joint transitions. Lower batch_size or raise n_steps / n_envs (a model "
                "loaded onto fewer env copies trains there with load(..., batch_size=...))."
            )

    def _setup_model(self) -> None:
        self._check_arguments()
        self._setup_team_model()
        self.clip_range = FloatSchedule(self.clip_range)
        if self.clip_range_vf is not None:
            self.clip_range_vf = FloatSchedule(self.clip_range_vf)
        assert self.n_agents is not None and self.state_dim is not None  # set from the env or the saved model
        # a MAPPORolloutBuffer (collect_rollouts asserts it): SB3 declares any RolloutBuffer
        buffer_class = cast("type[MAPPORolloutBuffer]", self.rollout_buffer_class or self.default_rollout_buffer_class)
        self.rollout_buffer = buffer_class(
            self.n_steps,
            self.observation_space,
            self.action_space,
            device=self.device,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            n_envs=self.n_envs // self.n_agents,  # env copies (SB3's n_envs counts VecEnv rows)
            n_agents=self.n_agents,
            state_dim=self.state_dim,
            **self._rollout_buffer_kwargs(),
        )
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            **self._policy_arguments({"share_parameters": self.share_parameters}),
        )
        self.policy = self.policy.to(self.device)

    def _rollout_buffer_kwargs(self) -> dict[str, Any]:
        """The buffer's keyword arguments: the user's ``rollout_buffer_kwargs`` (subclasses add theirs)."""
        return dict(self.rollout_buffer_kwargs)

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "policy.optimizer"], []

    # --- rollouts ---------------------------------------------------------------------------------
    def _obs_tensor(self, obs: np.ndarray) -> th.Tensor:
        """VecEnv rows ``(n_envs * n_agents, obs_dim)`` → ``(n_envs, n_agents, obs_dim)`` tensor."""
        assert self.n_agents is not None  # set with the env whose observations these are
        return rows_to_copies(th.as_tensor(obs, dtype=th.float32, device=self.device), self.n_agents)

    def _rollout_values(self, obs: th.Tensor, states: th.Tensor) -> dict[str, th.Tensor]:
        """Every critic's values of observations and states, by :attr:`value_keys`: what the buffer gets for the
        observations after the last step and, as bootstraps, for the terminal data at time limits."""
        return {"value": self.policy.predict_values(states, obs)}

    def _step_values(self, obs: th.Tensor, states: th.Tensor) -> dict[str, th.Tensor]:
        """The values stored with each step (:meth:`MAPPORolloutBuffer.add`'s value arguments): every critic's,
        unless a subclass fills some after the rollout in one forward (:meth:`_after_rollout`)."""
        return self._rollout_values(obs, states)

    def _after_rollout(self, rollout_buffer: MAPPORolloutBuffer) -> None:
        """Hook: after the rollout's last step, before its GAE (MA3PO: the proxy critic's values of every step)."""

    def _time_limit_truncations(self, dones: np.ndarray, infos: list[dict]) -> np.ndarray:
        """``(n_envs, n_agents)``: whether each row's episode ended at a time limit in this step."""
        assert self.n_agents is not None  # set with the env whose steps these are
        if not dones.any():
            return np.zeros((len(dones) // self.n_agents, self.n_agents), dtype=bool)
        truncated = np.array([bool(done and info.get("TimeLimit.truncated", False)) for done, info in zip(dones, infos)])
        return rows_to_copies(truncated, self.n_agents)

    def _terminal_tensors(self, copies: np.ndarray, infos: list[dict]) -> tuple[th.Tensor, th.Tensor]:
        """The terminal observations ``(k, n_agents, obs_dim)`` and states ``(k, state_dim)`` of ``copies``."""
        A = self.n_agents
        assert A is not None  # set with the env whose steps these are
        obs = np.stack([[infos[c * A + k]["terminal_observation"] for k in range(A)] for c in copies])
        states = np.stack([infos[c * A]["terminal_state"] for c in copies])
        return th.as_tensor(obs, dtype=th.float32, device=self.device), th.as_tensor(states, device=self.device)

    def _time_limit_bootstrap(self, truncated: np.ndarray, infos: list[dict]) -> dict[str, np.ndarray]:
        """``γ`` times each critic's value of the terminal data where an episode hit its time limit, else 0, by buffer
        argument (``value`` → ``bootstrap``, ``proxy_value`` → ``proxy_bootstrap``). The centralised critic's counts
        for every agent of the copy (the team's return goes on); another critic's only for the agents whose own
        episode was cut (an agent that left earlier had ended).

        :param truncated: ``(n_envs, n_agents)`` whether the agent's row reports a time-limit truncation
        """
        bootstrap = {key.replace("value", "bootstrap"): np.zeros(truncated.shape, dtype=np.float32) for key in self.value_keys}
        copies = np.flatnonzero(truncated.any(axis=1))
        if copies.size:
            obs, states = self._terminal_tensors(copies, infos)
            with th.inference_mode():
                values = self._rollout_values(obs, states)
            for key, value in values.items():
                cut = True if key == "value" else truncated[copies]
                bootstrap[key.replace("value", "bootstrap")][copies] = np.where(cut, self.gamma * value.cpu().numpy(), 0.0)
        return bootstrap

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """Fill the buffer with ``n_rollout_steps`` steps of every env copy (joint transitions).

        Unlike SB3's loop, the values come from the centralised critic on the global states that go with the
        observations, the buffer gets one team reward per copy, and ``num_timesteps`` counts joint steps.
        """
        assert self._last_obs is not None, "No previous observation was provided"
        assert isinstance(rollout_buffer, MAPPORolloutBuffer)
        assert self.n_agents is not None  # set with the env
        assert isinstance(self.action_space, spaces.Box)  # the only supported action space
        ma_env = find_ma_vec_env(env)
        policy = self.policy
        policy.set_training_mode(False)
        low, high = self.action_space.low, self.action_space.high
        n_steps = 0
        rollout_buffer.reset()
        callback.on_rollout_start()
        state_normalizer = policy.centralized_critic.state_normalizer
        while n_steps < n_rollout_steps:
            states = ma_env.states  # the global states that go with self._last_obs
            states_tensor = th.as_tensor(states, device=self.device)
            if state_normalizer is not None:
                state_normalizer.update(states_tensor)
            with th.inference_mode():  # one forward of the actors and the critic(s), no autograd bookkeeping
                obs_tensor = self._obs_tensor(self._last_obs)  # type: ignore[arg-type]
                actions_tensor, log_probs = policy.actor.sample(obs_tensor)
                values = self._step_values(obs_tensor, states_tensor)
            actions = actions_tensor.cpu().numpy()
            clipped_actions = np.clip(copies_to_rows(actions), low, high)  # SB3's PPO's names in the callbacks' locals
            new_obs, rewards, dones, infos = env.step(clipped_actions)
            self.num_timesteps += ma_env.n_envs  # joint env steps

            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1

            truncated = self._time_limit_truncations(dones, infos)
            rollout_buffer.add(
                rows_to_copies(self._last_obs, self.n_agents),  # type: ignore[arg-type]
                actions,
                ma_env.team_rewards(rewards) + np.float32(self.step_bonus),
                first_rows(self._last_episode_starts, self.n_agents),  # type: ignore[arg-type]
                log_probs,
                states,
                # by name: the value and bootstrap arguments of the buffer's add (mypy matches a ** to every parameter)
                **cast("dict[str, Any]", values),
                **cast("dict[str, Any]", self._time_limit_bootstrap(truncated, infos)),
            )
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones

        self._after_rollout(rollout_buffer)
        with th.inference_mode():
            # (a MultiAgentVecEnv's observations are an array: VecEnvObs also allows dicts and tuples)
            last_values = self._rollout_values(
                self._obs_tensor(cast(np.ndarray, new_obs)), th.as_tensor(ma_env.states, device=self.device)
            )
        rollout_buffer.compute_returns_and_advantage(last_values, first_rows(dones, self.n_agents))
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    # --- training ---------------------------------------------------------------------------------
    def _policy_learning_rate(self) -> float:
        """α of this policy phase: ``learning_rate``'s value times the factor ``lr_target_kl`` adapts (without
        ``lr_target_kl``, e.g. a model loaded with ``lr_target_kl=None``, the value itself)."""
        factor = self._lr_factor if self.lr_target_kl is not None else 1.0
        return self.lr_schedule(self._current_progress_remaining) * factor

    def _update_learning_rate(self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer) -> None:
        """SB3's, with the adaptive factor: every group of the optimizer(s) gets :meth:`_policy_learning_rate`."""
        learning_rate = self._policy_learning_rate()
        self.logger.record("train/learning_rate", learning_rate)
        for optimizer in optimizers if isinstance(optimizers, list) else [optimizers]:
            update_learning_rate(optimizer, learning_rate)

    def _adapt_learning_rate(self, approx_kl: float) -> None:
        """``lr_target_kl``'s rule, after a phase whose approximate KL was ``approx_kl``: the next phase's α."""
        if self.lr_target_kl is None or not np.isfinite(approx_kl):
            return
        if approx_kl > 2.0 * self.lr_target_kl:
            self._lr_factor /= 1.5
        elif approx_kl < 0.5 * self.lr_target_kl:
            self._lr_factor *= 1.5
        self._lr_factor = float(np.clip(self._lr_factor, LR_FACTOR_RANGE[0], LR_FACTOR_RANGE[1]))

    def _before_policy_phase(self) -> None:
        """Hook: runs at the start of :meth:`train`, before the PPO epochs (MA3PO: intrinsic rewards, proxy GAE)."""

    def _actor_advantages(self, batch: Any) -> th.Tensor:
        """Hook: the ``(B, n_agents)`` advantages that train the actors (MAPPO: the centralised critic's GAE)."""
        return batch.advantages

    def _extra_loss(self, policy: MAPPOPolicy, batch: Any, clip_range_vf: float | None) -> th.Tensor | None:
        """Hook: a loss added to each minibatch's PPO loss (MA3PO: its proxy critics' regression)."""
        return None

    def _before_optimizer_step(self, indices: th.Tensor, grad_norms: list[th.Tensor]) -> None:
        """Hook: after a minibatch's gradients are computed and clipped, before the step (MA3PO records the phase).

        :param indices: the minibatch's joint transitions in the rollout
        :param grad_norms: the gradient norm of each optimizer group before clipping
        """

    def _after_policy_phase(self) -> None:
        """Hook: runs after the PPO epochs, before the logging (MA3PO: the meta step on ``η``)."""

    def _minibatch_loss(
        self, policy: MAPPOPolicy, batch: Any, clip_range: float, clip_range_vf: float | None
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor, th.Tensor, th.Tensor | None, th.Tensor]:
        """The policy phase's loss of one minibatch, with ``policy`` (the model's, or a copy a replay runs).

        :return: the loss, its policy, critic and entropy parts, the extra (hook) loss, and the actors' log-probabilities
        """
        # Actors: the clipped surrogate on every agent sample of the minibatch
        mean, log_std = policy.actor.distribution(batch.observations)
        log_prob = policy.actor.log_prob_of(mean, log_std, batch.actions)
        advantages = self._actor_advantages(batch)
        if self.normalize_advantage and advantages.numel() > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        policy_loss = -clipped_surrogate(log_prob, batch.old_log_prob, advantages, clip_range)
        entropy_loss = -policy.actor.entropy().mean()
        # Centralised critic: regression on the GAE returns (in its normalised units with ValueNorm)
        critic = policy.centralized_critic
        critic_loss = value_loss(
            critic(batch.states, batch.observations), critic.normalize(batch.old_values), critic.normalize(batch.returns),
            clip_range_vf,
        )  # fmt: skip
        loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * critic_loss
        extra = self._extra_loss(policy, batch, clip_range_vf)
        if extra is not None:
            loss = loss + extra
        return loss, policy_loss, critic_loss, entropy_loss, extra, log_prob

    def train(self) -> None:
        """The PPO epochs: each minibatch of joint transitions trains every actor and the centralised critic."""
        policy = self.policy
        buffer = self.rollout_buffer
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)  # type: ignore[operator]
        clip_range_vf = (
            self.clip_range_vf(self._current_progress_remaining) if self.clip_range_vf is not None else None  # type: ignore[operator]
        )
        self._before_policy_phase()
        critic = policy.centralized_critic
        if critic.value_normalizer is not None:  # ValueNorm: the statistics of this rollout's returns join in
            critic.value_normalizer.update(th.as_tensor(buffer.returns, device=self.device))

        losses: list[th.Tensor] = []  # per minibatch: policy, value and entropy losses, clip fraction (no syncs)
        approx_kl_divs: list[th.Tensor] = []
        policy_steps = 0  # optimizer steps taken: n_epochs x minibatches, fewer when target_kl stops the phase
        grad_norms_before_clip: list[th.Tensor] = []  # the first group's (the actors and the critic), per step
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for indices in buffer.minibatch_indices(self.batch_size):
                batch = buffer.samples(indices)
                loss, policy_loss, critic_loss, entropy_loss, _, log_prob = self._minibatch_loss(
                    policy, batch, clip_range, clip_range_vf
                )

                # Early stopping on the approximate KL (SB3's estimator), before the step
                with th.no_grad():
                    log_ratio = log_prob - batch.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio)
                    clip_fraction = th.mean((th.abs(th.exp(log_ratio) - 1) > clip_range).float())
                approx_kl_divs.append(approx_kl_div)
                losses.append(th.stack([policy_loss.detach(), critic_loss.detach(), entropy_loss.detach(), clip_fraction]))
                if self.target_kl is not None and approx_kl_div.item() > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div.item():.2f}")
                    break

                # One gradient step, each optimizer group clipped on its own (MAPPO has one: actors and critic)
                policy.optimizer.zero_grad()
                loss.backward()
                grad_norms = clip_grad_norms_(policy.clip_groups, self.max_grad_norm)
                grad_norms_before_clip.append(grad_norms[0])
                self._before_optimizer_step(indices, grad_norms)
                policy.optimizer.step()
                policy_steps += 1
            self._n_updates += 1
            if not continue_training:
                break

        self._after_policy_phase()
        approx_kl = th.stack(approx_kl_divs).mean().item() if approx_kl_divs else float("nan")
        self._adapt_learning_rate(approx_kl)

        pg_loss, critic_loss_mean, entropy_loss_mean, clip_fraction_mean = th.stack(losses).mean(0).tolist()
        self.logger.record("train/entropy_loss", entropy_loss_mean)
        self.logger.record("train/policy_gradient_loss", pg_loss)
        self.logger.record("train/value_loss", critic_loss_mean)
        self.logger.record("train/approx_kl", approx_kl)
        self.logger.record("train/clip_fraction", clip_fraction_mean)
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_variance(buffer.values.ravel(), buffer.returns.ravel()))
        self.logger.record("train/std", th.exp(policy.actor.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/policy_steps", policy_steps)
        if grad_norms_before_clip:  # how much max_grad_norm acts: the mean norm before clipping, the share clipped
            norms = th.stack(grad_norms_before_clip)
            self.logger.record("train/grad_norm", norms.mean().item())
            self.logger.record("train/grad_clipped_fraction", (norms > self.max_grad_norm).float().mean().item())
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    def learn(
        self: SelfMAPPO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMAPPO:
        """Train for ``total_timesteps`` **joint** env steps (one step of one env copy, all agents)."""
        total_timesteps = check_learn_arguments(self.env, total_timesteps, log_interval)
        self._check_batch_fits_rollout()
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name or type(self).__name__,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
