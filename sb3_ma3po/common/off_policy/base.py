"""The base of the off-policy baselines (MADDPG, FacMADDPG, COVDN, COMIX): SB3's ``OffPolicyAlgorithm`` on a team."""

from __future__ import annotations

import io
import pathlib
import pickle
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, RolloutReturn, Schedule, TrainFreq, TrainFrequencyUnit
from stable_baselines3.common.utils import should_collect_more_steps
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs

from sb3_ma3po.common.base_class import MultiAgentMixin
from sb3_ma3po.common.off_policy.buffers import MultiAgentReplayBuffer
from sb3_ma3po.common.off_policy.type_aliases import MultiAgentReplayBufferSamples
from sb3_ma3po.common.save_util import SaveLoadMixin, save_atomically
from sb3_ma3po.common.utils import check_learn_arguments, check_number, check_positive_integer, is_integer
from sb3_ma3po.common.vec_env import find_ma_vec_env
from sb3_ma3po.common.vec_env.indexing import copies_to_rows, first_rows, rows_to_copies

SelfMultiAgentOffPolicy = TypeVar("SelfMultiAgentOffPolicy", bound="MultiAgentOffPolicyAlgorithm")


def _check_sizes(buffer_size: Any, learning_starts: Any, batch_size: Any, train_freq: Any) -> None:
    """Raise a ``ValueError`` naming the first size argument SB3 would take and then fail on (or loop forever
    with: ``train_freq=0`` collects nothing, ever)."""
    sizes = (("buffer_size", buffer_size, 1), ("batch_size", batch_size, 1), ("learning_starts", learning_starts, 0))
    for name, value, least in sizes:
        if not is_integer(value) or value < least:
            raise ValueError(f"{name} must be an integer >= {least}, got {value!r}.")
    expected = "a positive integer of env steps or a tuple (n >= 1, 'step' | 'episode')"
    message = f"train_freq must be {expected}, got {train_freq!r}."
    if isinstance(train_freq, tuple) and len(train_freq) != 2:  # (4,): an unpacking error; SB3 an IndexError
        raise ValueError(message)
    frequency, unit = train_freq if isinstance(train_freq, tuple) else (train_freq, "step")
    unit = unit.value if isinstance(unit, TrainFrequencyUnit) else unit  # as _setup_model converts it (and load finds)
    if not is_integer(frequency) or frequency < 1 or unit not in ("step", "episode"):
        raise ValueError(message)


class MultiAgentOffPolicyAlgorithm(MultiAgentMixin, SaveLoadMixin, OffPolicyAlgorithm):  # type: ignore[misc]  # predict: see MultiAgentMixin
    """Base of MADDPG, FacMADDPG, COVDN and COMIX: SB3's ``OffPolicyAlgorithm`` on a multi-agent VecEnv.

    - Rollouts store joint transitions (:class:`MultiAgentReplayBuffer`); ``num_timesteps``,
      ``total_timesteps``, ``learning_starts`` and ``buffer_size`` count joint env steps / transitions.
    - Exploration: uniform random actions before ``learning_starts``, then the greedy action plus Gaussian
      noise of std ``exploration_noise`` in the actions' ``[-1, 1]`` scale (FACMAC's ``act_noise``), clipped.
    - Targets follow the online networks by Polyak averaging with ``tau`` after every gradient step.
    - ``train_freq`` counts env steps (each is one step of every copy), ``gradient_steps`` per training.

    Subclasses set ``policy_aliases``, :attr:`fixed_policy_kwargs` (what the algorithm fixes in its policy, e.g.
    FacMADDPG's factored critic) and :attr:`aliases` (the policy's networks it reaches by name), and implement
    ``train``.

    :param policy: ``"MlpPolicy"``
    :param env: a :class:`~sb3_ma3po.MultiAgentVecEnv` or a registered env id
    :param learning_rate: learning rate of every network
    :param buffer_size: replay capacity, joint transitions
    :param learning_starts: joint env steps of uniform random actions before training starts
    :param batch_size: joint transitions per gradient step
    :param tau: Polyak coefficient of the target networks
    :param gamma: discount factor
    :param train_freq: env steps (of every copy) between trainings
    :param gradient_steps: gradient steps per training
    :param exploration_noise: std of the Gaussian noise on the actions' ``[-1, 1]`` scale
    :param max_grad_norm: gradient clipping
    :param share_parameters: one network of each kind for all agents (with agent id) or one per agent
    :param policy_kwargs: arguments of the policy
    :param stats_window_size: episodes averaged in ``rollout/ep_rew_mean`` (team returns)
    :param tensorboard_log: tensorboard folder
    :param verbose: 0, 1 or 2
    :param seed: random seed
    :param device: ``"cpu"``, ``"cuda"`` or ``"auto"``
    :param _init_setup_model: whether to build the networks at creation
    """

    fixed_policy_kwargs: ClassVar[dict[str, Any]] = {}
    aliases: ClassVar[tuple[str, ...]] = ()
    policy: Any
    replay_buffer: MultiAgentReplayBuffer

    def __init__(
        self,
        policy: str | type[BasePolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 10_000,
        batch_size: int = 100,
        tau: float = 0.001,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        exploration_noise: float = 0.1,
        max_grad_norm: float = 0.5,
        share_parameters: bool = True,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        sb3_env, ma_env = self._team_env(env, seed)
        super().__init__(
            policy,
            sb3_env,  # type: ignore[arg-type]  # None (load builds the model without an env): SB3 does not declare it
            learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            support_multi_env=True,
            monitor_wrapper=False,
            sde_support=False,
            supported_action_spaces=(spaces.Box,),
        )
        self.exploration_noise = exploration_noise
        self.max_grad_norm = max_grad_norm
        self.share_parameters = share_parameters
        self._episodes_at_dump = 0
        self._set_team(ma_env)
        if _init_setup_model:
            self._setup_model()

    def _check_arguments(self) -> None:
        """Raise a ``ValueError`` naming the first argument SB3 would take and then fail on (or loop forever with), or
        train on silently although it makes no sense (a NaN noise switched exploration off). Run by
        :meth:`_setup_model`, so that what ``load`` overrides is checked too."""
        _check_sizes(self.buffer_size, self.learning_starts, self.batch_size, self.train_freq)
        if not isinstance(self.train_freq, TrainFreq):  # a numpy integer: SB3 refuses it ("must be an integer and not 2")
            frequency, *unit = self.train_freq if isinstance(self.train_freq, tuple) else (self.train_freq,)
            self.train_freq = (int(frequency), *unit) if unit else int(frequency)  # type: ignore[assignment]
        self.buffer_size, self.learning_starts, self.batch_size = (
            int(self.buffer_size),
            int(self.learning_starts),
            int(self.batch_size),
        )
        if not is_integer(self.gradient_steps) or self.gradient_steps < -1:
            raise ValueError(
                f"gradient_steps must be an integer >= 0, or -1 (as many as env steps collected), got {self.gradient_steps!r}."
            )
        # Python numbers from here on: numpy scalars would turn the float32 arithmetic that uses them into float64
        self.gradient_steps = int(self.gradient_steps)
        self.tau = check_number("tau", self.tau, 0, 1, open_low=True)
        self.gamma = check_number("gamma", self.gamma, 0, 1)
        self.exploration_noise = check_number("exploration_noise", self.exploration_noise, 0)
        self.max_grad_norm = check_number("max_grad_norm", self.max_grad_norm, 0, open_low=True, finite=False)
        self._stats_window_size = check_positive_integer("stats_window_size", self._stats_window_size)
        # share_parameters: checked by the policy it is passed to (MultiAgentPolicy)

    def _setup_model(self) -> None:
        self._check_arguments()
        self._setup_team_model()
        assert self.n_agents is not None and self.state_dim is not None  # set from the env or the saved model
        self.replay_buffer = MultiAgentReplayBuffer(
            self.buffer_size,
            self.observation_space,
            self.action_space,
            device=self.device,
            n_agents=self.n_agents,
            state_dim=self.state_dim,
        )
        self.policy = self.policy_class(
            self.observation_space,
            self.action_space,
            self.lr_schedule,
            **self._policy_arguments({"share_parameters": self.share_parameters}, self.fixed_policy_kwargs),
        ).to(self.device)
        self._convert_train_freq()
        for name in self.aliases:  # e.g. self.actor is self.policy.actor
            setattr(self, name, getattr(self.policy, name))

    def save_replay_buffer(self, path: str | pathlib.Path | io.BufferedIOBase) -> None:
        """SB3's (a pickle; a path without a suffix gets ``.pkl``), written atomically: a save that fails or is
        interrupted leaves the previous file as it was (SB3's truncates it)."""
        if self.replay_buffer is None:
            raise ValueError("There is no replay buffer to save (the model has not been set up with an env).")
        buffer = self.replay_buffer
        save_atomically(lambda file: pickle.dump(buffer, file, protocol=pickle.HIGHEST_PROTOCOL), path, suffix="pkl")

    def load_replay_buffer(self, path: Any, truncate_last_traj: bool = True) -> None:
        """SB3's, refusing a buffer of another team (agents, observation and action sizes, state size), which
        would otherwise load and fail at the first gradient step with a numpy shape error, and anything that is not
        a replay buffer; the current buffer stays whenever loading fails. A buffer of the same team from another of
        the package's algorithms loads (same format)."""
        current = self.replay_buffer
        try:
            super().load_replay_buffer(path, truncate_last_traj)
        except BaseException:
            self.replay_buffer = current
            raise
        loaded = self.replay_buffer
        assert isinstance(self.action_space, spaces.Box)  # the only supported action space
        expected = (self.n_agents, tuple(self.observation_space.shape), int(self.action_space.shape[0]), self.state_dim)
        found = None
        if isinstance(loaded, MultiAgentReplayBuffer):
            found = (
                loaded.n_agents,
                tuple(loaded.observations.shape[2:]),
                int(loaded.actions.shape[-1]),
                loaded.states.shape[1],
            )
        if found != expected:
            self.replay_buffer = current
            raise ValueError(
                f"The replay buffer {str(path)!r} is of another team: (n_agents, padded observation shape, padded action "
                f"size, state size) = {found or type(loaded).__name__}, this model's {expected}."
            )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *self.aliases]

    # --- acting -----------------------------------------------------------------------------------
    def _exploring_actions(self, n_rows: int) -> np.ndarray:
        """Scaled ``[-1, 1]`` actions: uniform before ``learning_starts``, then greedy + Gaussian noise."""
        assert isinstance(self.action_space, spaces.Box)  # the only supported action space
        if self.num_timesteps < self.learning_starts:
            return np.random.uniform(-1.0, 1.0, size=(n_rows, *self.action_space.shape)).astype(np.float32)
        with th.no_grad():
            obs = th.as_tensor(self._last_obs, dtype=th.float32, device=self.device)
            assert self.n_agents is not None  # set with the env
            scaled = copies_to_rows(self.policy.greedy_scaled_actions(rows_to_copies(obs, self.n_agents))).cpu().numpy()
        if self.exploration_noise > 0:
            scaled = scaled + self.exploration_noise * np.random.randn(*scaled.shape).astype(np.float32)
        return np.clip(scaled, -1.0, 1.0)

    def collect_rollouts(
        self,
        env: VecEnv,
        callback: BaseCallback,
        train_freq: TrainFreq,
        replay_buffer: ReplayBuffer,
        action_noise: Any = None,
        learning_starts: int = 0,
        log_interval: int | None = None,
    ) -> RolloutReturn:
        """Step every copy ``train_freq`` times, storing joint transitions; ``num_timesteps`` counts joint steps."""
        ma_env = find_ma_vec_env(env)
        n, A = ma_env.n_envs, ma_env.n_agents
        self.policy.set_training_mode(False)
        vec_normalize = self._vec_normalize_env
        num_collected_steps, num_collected_episodes = 0, 0
        callback.on_rollout_start()
        continue_training = True
        while should_collect_more_steps(train_freq, num_collected_steps, num_collected_episodes):
            states = ma_env.states
            # SB3's names in the callbacks' locals: buffer_actions as stored ([-1, 1]), actions as the env gets them
            buffer_actions = self._exploring_actions(env.num_envs)
            actions = self.policy.unscale_action(buffer_actions)
            new_obs, rewards, dones, infos = env.step(actions)
            self.num_timesteps += n
            num_collected_steps += 1
            callback.update_locals(locals())
            if not callback.on_step():
                return RolloutReturn(num_collected_steps * n, num_collected_episodes, continue_training=False)
            self._update_info_buffer(infos, dones)

            last_obs: VecEnvObs | None
            next_obs: VecEnvObs
            if vec_normalize is not None:
                last_obs, next_obs, rewards = (
                    self._last_original_obs,
                    vec_normalize.get_original_obs(),
                    vec_normalize.get_original_reward(),
                )
            else:
                last_obs, next_obs = self._last_obs, new_obs
            next_obs = np.array(next_obs, dtype=np.float32)
            next_states = ma_env.states.copy()
            terminated = np.zeros(n, dtype=np.float32)
            for c in np.flatnonzero(first_rows(dones, A)):
                first = c * A
                for row in range(first, first + A):
                    terminal = infos[row]["terminal_observation"]
                    next_obs[row] = vec_normalize.unnormalize_obs(terminal) if vec_normalize is not None else terminal
                next_states[c] = infos[first]["terminal_state"]
                terminated[c] = float(not any(infos[row].get("TimeLimit.truncated", False) for row in range(first, first + A)))
                num_collected_episodes += 1
                self._episode_num += 1
            replay_buffer.add_joint(  # type: ignore[attr-defined]
                rows_to_copies(np.asarray(last_obs, dtype=np.float32), A),
                rows_to_copies(next_obs, A),
                rows_to_copies(buffer_actions, A),
                states,
                next_states,
                ma_env.team_rewards(np.asarray(rewards)),
                terminated,
            )
            self._last_obs = new_obs  # type: ignore[assignment]  # SB3 declares no tuple observations (VecEnvObs has them)
            if vec_normalize is not None:
                self._last_original_obs = vec_normalize.get_original_obs()
            self._update_current_progress_remaining(self.num_timesteps, self._total_timesteps)  # schedules, as SB3
            self._on_step()
            if log_interval is not None and self._episode_num - self._episodes_at_dump >= log_interval:
                self._episodes_at_dump = self._episode_num
                self.dump_logs()
        callback.on_rollout_end()
        return RolloutReturn(num_collected_steps * n, num_collected_episodes, continue_training)

    # --- training ---------------------------------------------------------------------------------
    def _td_target(self, data: MultiAgentReplayBufferSamples) -> th.Tensor:
        """``y = r + γ (1 − done) Q'_tot(s', z', greedy'(z'))`` from the target networks (``done`` only at
        terminations: time limits bootstrap)."""
        policy = self.policy
        with th.no_grad():
            next_actions = policy.greedy_scaled_actions(data.next_observations, target=True)
            next_q = policy.q_total(data.next_observations, next_actions, data.next_states, target=True)
            return data.rewards + (1.0 - data.dones) * self.gamma * next_q

    @th.no_grad()
    def _soft_update(self, online: th.nn.Module, target: th.nn.Module) -> None:
        """SB3's ``polyak_update`` (``target = (1 - tau) target + tau online``, bit for bit), in two kernels for all
        the parameters instead of two per parameter."""
        targets: list[th.Tensor] = list(target.parameters())
        params: list[th.Tensor] = list(online.parameters())
        if len(targets) != len(params):
            raise ValueError(f"The target network has {len(targets)} parameters, the online one {len(params)}.")
        if not targets:  # e.g. VDN's mixer, a sum
            return
        th._foreach_mul_(targets, 1 - self.tau)
        th._foreach_add_(targets, params, alpha=self.tau)

    def learn(
        self: SelfMultiAgentOffPolicy,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMultiAgentOffPolicy:
        """Train for ``total_timesteps`` **joint** env steps; ``log_interval`` counts team episodes."""
        total_timesteps = check_learn_arguments(self.env, total_timesteps, log_interval)
        if reset_num_timesteps:  # SB3 sets the episode count back to 0: so is the count at the last log dump
            self._episodes_at_dump = 0
        return super().learn(
            total_timesteps, callback, log_interval, tb_log_name or type(self).__name__, reset_num_timesteps, progress_bar
        )
