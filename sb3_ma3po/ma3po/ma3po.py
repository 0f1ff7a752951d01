"""MA3PO: Multi-Agent Proxy Proximal Policy Optimization (Fang 2022), with MAPPO as its intrinsic-off path."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import RolloutBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, explained_variance, update_learning_rate
from stable_baselines3.common.vec_env import VecEnv
from torch.nn import functional as F

from sb3_ma3po.common.buffers import MultiAgentRolloutBuffer
from sb3_ma3po.common.callbacks import JointProgressBarCallback
from sb3_ma3po.common.meta_gradient import (
    Parameters,
    clipped_surrogate,
    intrinsic_surrogate,
    meta_coefficients,
    ppo_objective_gradient,
)
from sb3_ma3po.common.policies import MA3POPolicy
from sb3_ma3po.common.save_util import SaveLoadMixin
from sb3_ma3po.common.team import TeamMixin
from sb3_ma3po.common.vec_env import find_ma_vec_env, make_ma_vec_env
from sb3_ma3po.ma3po.policies import MlpPolicy

SelfMA3PO = TypeVar("SelfMA3PO", bound="MA3PO")


@dataclass
class Linearization:
    """The policy step linearised around ``θ_old``: what the meta-gradient differentiates (SPEC step 5)."""

    old_params: Parameters  # θ_old, the parameters that collected the samples
    observations: th.Tensor  # (N, n_agents, obs_dim)
    actions: th.Tensor  # (N, n_agents, act_dim)
    step_size: float  # α


class MA3PO(TeamMixin, SaveLoadMixin, OnPolicyAlgorithm):
    """Multi-Agent Proxy Proximal Policy Optimization (MA3PO).

    Paper: "Meta Proximal Policy Optimization for Cooperative Multi-Agent Continuous Control",
    Boli Fang, M.Sc. thesis, Indiana University, 2022; the precise reading implemented here is
    ``shared/SPEC.md``. Decentralised Gaussian actors ``π_θ(u^a|z^a)`` act on their own observations; a
    centralised critic ``V_ϕ(s)`` sees the global state; each agent has an intrinsic reward
    ``r_in = η(z^a, u^a)`` and a proxy critic ``V^proxy(z^a)``. One iteration:

    1. roll out; 2. ``r_in`` and the proxy reward ``r + λ r_in`` (eq. 3.2); 3. extrinsic GAE from
    ``V_ϕ`` on the team reward, proxy GAE per agent (both bootstrap time limits); 4. PPO epochs on the
    proxy advantage (eq. 4.2, 4.4) with both critics' regression; 5. one meta step on ``η``: the gradient
    of ``J^PPO`` (extrinsic advantage) at the updated policy, chained through the linearised policy step
    by one Jacobian-vector product (eq. 4.5-4.7, :mod:`sb3_ma3po.common.meta_gradient`).

    With ``use_intrinsic=False`` this is MAPPO (:class:`~sb3_ma3po.MAPPO`): no ``η``, no proxy critic, the
    actor is trained on the centralised critic's advantage — the same code path.

    **Counting**: ``total_timesteps``, ``num_timesteps``, ``n_steps`` and ``batch_size`` count *joint*
    environment steps / transitions — one step of one env copy, all agents together — as the thesis and
    MARL papers do: ``learn(1_000_000)`` samples 10^6 joint steps whatever the number of agents.
    A rollout holds ``n_steps * n_envs`` joint transitions; a minibatch of ``batch_size`` of them trains the
    actor on their ``batch_size * n_agents`` agent samples and the centralised critic on their states.

    :param policy: the policy model (``"MlpPolicy"``)
    :param env: a :class:`~sb3_ma3po.MultiAgentVecEnv` (from :func:`~sb3_ma3po.make_ma_vec_env`, possibly in
        ``VecNormalize``) or a registered env id
    :param learning_rate: α, learning rate of actor and critics (float or schedule)
    :param n_steps: steps per env copy per rollout
    :param batch_size: minibatch size, in joint transitions
    :param n_epochs: epochs of the policy phase
    :param gamma: discount factor
    :param gae_lambda: λ of GAE (both advantage estimates)
    :param clip_range: PPO clipping ε (float or schedule), also in ``J^PPO`` of the meta step
    :param clip_range_vf: value clipping for both critics (``None``: no clipping)
    :param normalize_advantage: normalise advantages (per minibatch in the policy phase, per batch in
        the meta step)
    :param ent_coef: entropy coefficient
    :param vf_coef: value-loss coefficient (both critics)
    :param max_grad_norm: gradient clipping of the policy phase
    :param use_sde: not supported (must be ``False``; kept for SB3's signature)
    :param sde_sample_freq: unused
    :param rollout_buffer_class: the buffer class (default :class:`MultiAgentRolloutBuffer`)
    :param rollout_buffer_kwargs: its extra keyword arguments
    :param target_kl: early stopping of the policy phase at this approximate KL
    :param stats_window_size: episodes averaged in ``rollout/ep_rew_mean`` (team returns)
    :param tensorboard_log: tensorboard log folder
    :param policy_kwargs: extra arguments of the policy (see :class:`~sb3_ma3po.common.policies.MA3POPolicy`)
    :param verbose: 0, 1 or 2
    :param seed: random seed (torch, numpy, the env copies)
    :param device: ``"cpu"``, ``"cuda"`` or ``"auto"``
    :param intrinsic_coef: λ of eq. 3.2, weight of the intrinsic reward in the proxy reward (1e-2)
    :param intrinsic_lr: β, learning rate of ``η`` (float or schedule; 1e-3)
    :param meta_samples: ``"importance"`` (default): the meta step reuses this iteration's rollout with
        the importance ratio ``π_θupd/π_θold``; ``"fresh"``: it waits for the next rollout, which ``θ_upd``
        collected, and differentiates the stored linearisation of this iteration (Algorithm 1's two variants)
    :param share_parameters: one actor / proxy critic / ``η`` for all agents with an agent one-hot (default,
        as MAPPO and the thesis' ablation 5.1.1) or one per agent (batched, no Python loop over agents)
    :param use_intrinsic: ``False`` switches the intrinsic part off: MAPPO
    :param _init_setup_model: whether to build the networks at creation
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MlpPolicy}
    policy: MA3POPolicy
    rollout_buffer: MultiAgentRolloutBuffer

    def __init__(
        self,
        policy: str | type[MA3POPolicy],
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
        rollout_buffer_class: type[RolloutBuffer] | None = None,
        rollout_buffer_kwargs: dict[str, Any] | None = None,
        target_kl: float | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        intrinsic_coef: float = 1e-2,
        intrinsic_lr: float | Schedule = 1e-3,
        meta_samples: str = "importance",
        share_parameters: bool = True,
        use_intrinsic: bool = True,
        _init_setup_model: bool = True,
    ):
        if isinstance(env, str):
            env = make_ma_vec_env(env, n_envs=1, seed=seed)
        if use_sde:
            raise ValueError(f"{type(self).__name__} does not support gSDE (use_sde=True); its actors are Gaussian.")
        if meta_samples not in ("importance", "fresh"):
            raise ValueError(f"meta_samples must be 'importance' or 'fresh', got {meta_samples!r}.")
        ma_env = self._ma_env_of(env) if env is not None else None
        super().__init__(
            policy,
            env,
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
        self.intrinsic_coef = intrinsic_coef
        self.intrinsic_lr = intrinsic_lr
        self.meta_samples = meta_samples
        self.share_parameters = share_parameters
        self.use_intrinsic = use_intrinsic
        self._pending_linearization: Linearization | None = None
        self._set_team(ma_env)
        if ma_env is not None:
            rollout_size = n_steps * ma_env.n_envs
            if batch_size < 1 or (normalize_advantage and batch_size < 2):
                raise ValueError(f"batch_size must be at least {2 if normalize_advantage else 1}, got {batch_size}.")
            if batch_size > rollout_size:
                raise ValueError(
                    f"batch_size={batch_size} is larger than the rollout: n_steps * n_envs = {n_steps} * {ma_env.n_envs} "
                    f"= {rollout_size} joint transitions. Lower batch_size or raise n_steps / n_envs."
                )
        if _init_setup_model:
            self._setup_model()

    # --- setup ------------------------------------------------------------------------------------
    def _setup_model(self) -> None:
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        if self.env is not None:
            self._check_team(self.env)
        self.clip_range = FloatSchedule(self.clip_range)
        if self.clip_range_vf is not None:
            if isinstance(self.clip_range_vf, (float, int)) and self.clip_range_vf <= 0:
                raise ValueError("clip_range_vf must be positive, pass None to deactivate value clipping.")
            self.clip_range_vf = FloatSchedule(self.clip_range_vf)
        self.intrinsic_lr_schedule = FloatSchedule(self.intrinsic_lr)
        buffer_class = self.rollout_buffer_class or MultiAgentRolloutBuffer
        self.rollout_buffer = buffer_class(
            self.n_steps,
            self.observation_space,
            self.action_space,
            device=self.device,
            gamma=self.gamma,
            gae_lambda=self.gae_lambda,
            n_envs=self.n_env_copies or 1,
            n_agents=self.n_agents,
            state_dim=self.state_dim,
            intrinsic_coef=self.intrinsic_coef,
            use_intrinsic=self.use_intrinsic,
            **self.rollout_buffer_kwargs,
        )
        self.policy = self.policy_class(  # type: ignore[assignment]
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            n_agents=self.n_agents,
            state_dim=self.state_dim,
            action_mask=self.action_mask,
            share_parameters=self.share_parameters,
            use_intrinsic=self.use_intrinsic,
            intrinsic_lr_schedule=self.intrinsic_lr_schedule,
            **self.policy_kwargs,
        )
        self.policy = self.policy.to(self.device)

    def _init_callback(self, callback: MaybeCallback, progress_bar: bool = False) -> BaseCallback:
        callback = super()._init_callback(callback, progress_bar=False)
        if progress_bar:  # SB3's bar counts rows; ours counts joint env steps
            callback = CallbackList([callback, JointProgressBarCallback()])
            callback.init_callback(self)
        return callback

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "policy.optimizer"]
        if self.use_intrinsic:
            state_dicts.append("policy.intrinsic_optimizer")
        return state_dicts, []

    # --- rollouts ---------------------------------------------------------------------------------
    def _obs_tensor(self, obs: np.ndarray) -> th.Tensor:
        """``(n_envs * n_agents, obs_dim)`` rows → ``(n_envs, n_agents, obs_dim)`` tensor."""
        return th.as_tensor(obs, dtype=th.float32, device=self.device).reshape(-1, self.n_agents, obs.shape[-1])

    def _time_limit_bootstrap(self, dones: np.ndarray, infos: list[dict]) -> tuple[np.ndarray, np.ndarray]:
        """``γ V(terminal state)`` per copy and ``γ V^proxy(terminal obs)`` per agent where a time limit hit."""
        n, A = self.n_env_copies, self.n_agents
        bootstrap = np.zeros(n, dtype=np.float32)
        proxy_bootstrap = np.zeros((n, A), dtype=np.float32)
        if not dones.any():
            return bootstrap, proxy_bootstrap
        truncated = np.array([bool(done and info.get("TimeLimit.truncated", False)) for done, info in zip(dones, infos)])
        if not truncated.any():
            return bootstrap, proxy_bootstrap
        truncated = truncated.reshape(n, A)
        copies = np.flatnonzero(truncated.any(axis=1))
        with th.no_grad():
            states = np.stack([infos[c * A]["terminal_state"] for c in copies])
            values = self.policy.predict_values(th.as_tensor(states, device=self.device))
            bootstrap[copies] = self.gamma * values.cpu().numpy()
            if self.use_intrinsic:
                obs = np.stack([np.stack([infos[c * A + k]["terminal_observation"] for k in range(A)]) for c in copies])
                proxy_values = self.policy.predict_proxy_values(th.as_tensor(obs, dtype=th.float32, device=self.device))
                proxy_bootstrap[copies] = self.gamma * proxy_values.cpu().numpy() * truncated[copies]
        return bootstrap, proxy_bootstrap

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        rollout_buffer: RolloutBuffer,
        n_rollout_steps: int,
    ) -> bool:
        """Roll out the decentralised actors; store per-agent data, global states, team rewards and values.

        ``num_timesteps`` grows by ``n_envs`` (env copies) per step: it counts joint env steps.
        """
        assert self._last_obs is not None, "No previous observation was provided"
        assert isinstance(rollout_buffer, MultiAgentRolloutBuffer)
        ma_env = find_ma_vec_env(env)
        policy = self.policy
        policy.set_training_mode(False)
        low, high = self.action_space.low, self.action_space.high
        n_steps = 0
        rollout_buffer.reset()
        callback.on_rollout_start()
        proxy_values = None
        while n_steps < n_rollout_steps:
            states = ma_env.states  # the global states that go with self._last_obs
            with th.no_grad():
                obs_tensor = self._obs_tensor(self._last_obs)  # type: ignore[arg-type]
                actions_tensor, log_probs = policy.actor.sample(obs_tensor)
                values = policy.predict_values(th.as_tensor(states, device=self.device))
                if self.use_intrinsic:
                    proxy_values = policy.predict_proxy_values(obs_tensor)
            actions = actions_tensor.reshape(env.num_envs, -1).cpu().numpy()
            clipped_actions = np.clip(actions, low, high)
            new_obs, rewards, dones, infos = env.step(clipped_actions)
            self.num_timesteps += ma_env.n_envs  # joint env steps

            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1

            bootstrap, proxy_bootstrap = self._time_limit_bootstrap(dones, infos)
            rollout_buffer.add(
                self._last_obs,  # type: ignore[arg-type]
                actions,
                ma_env.team_rewards(rewards),
                self._last_episode_starts[:: self.n_agents],  # type: ignore[index]
                log_probs,
                states,
                values,
                bootstrap,
                proxy_values,
                proxy_bootstrap,
            )
            self._last_obs = new_obs  # type: ignore[assignment]
            self._last_episode_starts = dones

        with th.no_grad():
            last_values = policy.predict_values(th.as_tensor(ma_env.states, device=self.device))
            last_proxy_values = policy.predict_proxy_values(self._obs_tensor(new_obs)) if self.use_intrinsic else None
        rollout_buffer.compute_returns_and_advantage(last_values, dones[:: self.n_agents], last_proxy_values)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True

    # --- training ---------------------------------------------------------------------------------
    def _extrinsic_advantages(self, flat: dict[str, th.Tensor]) -> th.Tensor:
        """``Â^ex`` per agent sample ``(N, n_agents)``, normalised over the batch's agent samples if
        ``normalize_advantage`` (as the policy phase normalises its minibatches)."""
        advantages = flat["extrinsic_advantages"][:, None].expand_as(flat["old_log_prob"])
        if self.normalize_advantage and advantages.numel() > 1:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        return advantages

    def _meta_step(self, flat: dict[str, th.Tensor], linearization: Linearization, clip_range: float) -> None:
        """Step ``η`` along ``∇_η J^PPO`` (SPEC step 5): ``d`` on ``flat`` at the current actor, chained
        through ``linearization`` by one JVP; ``η`` ascends ``mean c_t r_in,t``."""
        policy = self.policy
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

    def train(self) -> None:
        """Intrinsic rewards and proxy advantages, the PPO epochs, then the meta step on ``η``."""
        policy = self.policy
        buffer = self.rollout_buffer
        policy.set_training_mode(True)
        self._update_learning_rate(policy.optimizer)
        progress = self._current_progress_remaining
        step_size = self.lr_schedule(progress)  # α
        clip_range = self.clip_range(progress)  # type: ignore[operator]
        clip_range_vf = self.clip_range_vf(progress) if self.clip_range_vf is not None else None  # type: ignore[operator]

        old_params: Parameters = {}
        if self.use_intrinsic:
            update_learning_rate(policy.intrinsic_optimizer, self.intrinsic_lr_schedule(progress))
            self.logger.record("train/intrinsic_lr", self.intrinsic_lr_schedule(progress))
            if self.meta_samples == "fresh" and self._pending_linearization is not None:
                # d on the rollout θ_upd collected (ratio 1), against the previous iteration's linearisation
                self._meta_step(buffer.flat_tensors(), self._pending_linearization, clip_range)
            with th.no_grad():
                observations = th.as_tensor(buffer.observations, device=self.device)
                actions = th.as_tensor(buffer.actions, device=self.device)
                intrinsic_rewards = policy.intrinsic_reward(observations, actions).cpu().numpy()
            buffer.compute_proxy_returns_and_advantage(intrinsic_rewards)
            self.logger.record("train/intrinsic_reward_mean", float(intrinsic_rewards.mean()))
            self.logger.record("train/intrinsic_reward_std", float(intrinsic_rewards.std()))
            old_params = {name: p.detach().clone() for name, p in policy.actor.named_parameters()}

        entropy_losses, pg_losses, value_losses, proxy_value_losses, clip_fractions = [], [], [], [], []
        approx_kl_divs: list[float] = []
        continue_training = True
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for batch in buffer.get(self.batch_size):
                mean, log_std = policy.actor.distribution(batch.observations)
                log_prob = policy.actor.log_prob_of(mean, log_std, batch.actions)
                advantages = batch.advantages
                if self.normalize_advantage and advantages.numel() > 1:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
                policy_loss = -clipped_surrogate(log_prob, batch.old_log_prob, advantages, clip_range)
                entropy_loss = -policy.actor.entropy().mean()

                value_loss = self._value_loss(
                    policy.predict_values(batch.states), batch.old_values, batch.returns, clip_range_vf
                )
                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                if self.use_intrinsic:
                    proxy_value_loss = self._value_loss(
                        policy.predict_proxy_values(batch.observations),
                        batch.old_proxy_values,
                        batch.proxy_returns,
                        clip_range_vf,
                    )
                    loss = loss + self.vf_coef * proxy_value_loss
                    proxy_value_losses.append(proxy_value_loss.item())

                with th.no_grad():
                    log_ratio = log_prob - batch.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).item()
                    clip_fractions.append(th.mean((th.abs(th.exp(log_ratio) - 1) > clip_range).float()).item())
                approx_kl_divs.append(approx_kl_div)
                pg_losses.append(policy_loss.item())
                value_losses.append(value_loss.item())
                entropy_losses.append(entropy_loss.item())
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break

                policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(policy.policy_phase_parameters, self.max_grad_norm)
                policy.optimizer.step()
            self._n_updates += 1
            if not continue_training:
                break

        if self.use_intrinsic:
            flat = buffer.flat_tensors()
            linearization = Linearization(old_params, flat["observations"], flat["actions"], step_size)
            if self.meta_samples == "importance":
                self._meta_step(flat, linearization, clip_range)
            else:
                self._pending_linearization = linearization

        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        if self.use_intrinsic:
            self.logger.record("train/proxy_value_loss", np.mean(proxy_value_losses))
            self.logger.record(
                "train/proxy_explained_variance", explained_variance(buffer.proxy_values.ravel(), buffer.proxy_returns.ravel())
            )
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_variance(buffer.values.ravel(), buffer.returns.ravel()))
        self.logger.record("train/std", th.exp(policy.actor.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)

    @staticmethod
    def _value_loss(values: th.Tensor, old_values: th.Tensor, returns: th.Tensor, clip_range_vf: float | None) -> th.Tensor:
        if clip_range_vf is not None:
            values = old_values + th.clamp(values - old_values, -clip_range_vf, clip_range_vf)
        return F.mse_loss(returns, values)

    # --- acting ---------------------------------------------------------------------------------
    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray | dict[str, np.ndarray], tuple[np.ndarray, ...] | None]:
        """Decentralised actions from per-agent observations.

        :param observation: rows in the VecEnv's layout ``(n_envs * n_agents, obs_dim)`` (agent ``i % n_agents``),
            or a PettingZoo-style dict ``{agent: observation}`` of one env (unpadded observations)
        :return: actions in the same form (a dict holds each agent's own, unpadded action), and ``None``
        """
        return self._predict_team(observation, state, episode_start, deterministic)

    def learn(
        self: SelfMA3PO,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 1,
        tb_log_name: str = "MA3PO",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMA3PO:
        """Train for ``total_timesteps`` **joint** env steps (one step of one env copy, all agents)."""
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
