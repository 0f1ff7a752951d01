"""Gymnasium-Robotics' MaMuJoCo env with the few things :mod:`sb3_ma3po` needs defined (imported lazily)."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium_robotics.envs.multiagent_mujoco.mujoco_multi import MultiAgentMujocoEnv

from sb3_ma3po.envs.mamujoco_obs import Inexpressible, ObservationBuilder
from sb3_ma3po.envs.mamujoco_single_agent import fast_single_agent_step, is_pass_through_wrapper

# What step_padded does without calling step: a subclass or instance overriding one of these goes through step.
_STEP_METHODS = frozenset({"step", "map_local_actions_to_global_action", "_get_obs", "_step_single_agent_env"})


class _RememberObservation(gymnasium.Wrapper):
    """Keeps the single-agent env's last observation, which is MaMuJoCo's global state."""

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        observation, info = self.env.reset(**kwargs)
        self.last_observation = observation
        return observation, info

    def step(self, action: np.ndarray) -> tuple:
        observation, *rest = self.env.step(action)
        self.last_observation = observation
        return (observation, *rest)


def _returns_its_own_observation(env: gymnasium.Env) -> bool:
    """Whether ``env.step``/``reset`` return the MuJoCo env's ``_get_obs()`` (only pass-through wrappers)."""
    while isinstance(env, gymnasium.Wrapper):
        if not is_pass_through_wrapper(type(env)):  # what gymnasium.make (and rl_zoo3's patch) add
            return False
        env = env.env
    return True


def _is_sequence_of_str(value: Any) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, str) and all(isinstance(c, str) for c in value)


def _check_arguments(
    agent_conf: str | None,
    agent_obsk: int | None,
    local_categories: Sequence[Sequence[str]] | None,
    global_categories: Sequence[str] | None,
) -> None:
    """``ValueError`` naming the argument for what Gymnasium-Robotics would fail on obscurely, or silently."""
    if agent_conf is None:
        return  # single agent: Gymnasium-Robotics ignores agent_obsk and the categories
    if agent_obsk is not None and (isinstance(agent_obsk, bool) or not isinstance(agent_obsk, (int, np.integer))):
        raise ValueError(f"agent_obsk must be None or an integer >= 0 (graph distance), got {agent_obsk!r}.")
    if agent_obsk is not None and agent_obsk < 0:
        raise ValueError(f"agent_obsk must be None or an integer >= 0 (graph distance), got {agent_obsk}.")
    if local_categories is not None:
        if isinstance(local_categories, str) or not isinstance(local_categories, Sequence):
            raise ValueError(
                f"local_categories must be a list of lists of categories, one per depth, got {local_categories!r}."
            )
        if not all(_is_sequence_of_str(depth) for depth in local_categories):
            raise ValueError(
                f"local_categories must be a list of lists of category names (e.g. [['qpos', 'qvel'], ['qpos']]), "
                f"got {local_categories!r}."
            )
        if agent_obsk is not None and len(local_categories) < agent_obsk + 1:
            raise ValueError(
                f"local_categories has {len(local_categories)} depths, agent_obsk={agent_obsk} needs {agent_obsk + 1} "
                "(one list of categories for each distance 0..agent_obsk)."
            )
    if global_categories is not None and not _is_sequence_of_str(global_categories):
        hint = f" (did you mean ({global_categories!r},)?)" if isinstance(global_categories, str) else ""
        raise ValueError(f"global_categories must be a tuple of category names, got {global_categories!r}{hint}.")


class MaMuJoCoEnv(MultiAgentMujocoEnv):
    """Gymnasium-Robotics' ``MultiAgentMujocoEnv``, same observations, rewards and dynamics, with:

    - the single-agent robot's step (Hopper, Walker2d, HalfCheetah, Ant, Humanoid, HumanoidStandup) by
      :mod:`sb3_ma3po.envs.mamujoco_single_agent`: the same observation, reward, ends and info (every key,
      value and type) as gymnasium's ``step`` under its wrappers, with each quantity computed once; other
      robots, subclasses, other wrappers and ``render_mode="human"`` keep gymnasium's step
      (``single_agent_step`` is then ``None`` and ``single_agent_step_fallback_reason`` says why);
    - every agent's observation by one gather per step (:mod:`sb3_ma3po.envs.mamujoco_obs`), bit-identical
      to Gymnasium-Robotics' ``build_obs``, which the original runs in Python for every agent and body
      part; envs whose observations the gather cannot express keep the original path
      (``observation_builder`` is then ``None`` and ``observation_fallback_reason`` says why);
    - ``state()`` served from the observation the single-agent env already computed in ``step``/``reset``
      (the original computes it a second time), and so is the observation of the single agent of
      ``agent_conf=None`` / ``agent_obsk=None``; where the single-agent env has wrappers that may change
      its observation, or renders to a window (``render_mode="human"``, whose viewer may move the body),
      both are computed afresh as in the original;
    - :meth:`step_padded`, the same step for ``make_ma_vec_env``'s per-copy pass: the global action taken from
      the copy's padded action rows and the observations gathered into its padded observation rows, one take
      each way, instead of dicts of per-agent arrays;
    - the local→global action map by precomputed index arrays (the original loops over body parts in
      Python with a NaN check per part; the partition is checked once here instead);
    - ``render_mode`` and ``metadata["render_fps"]`` defined (the original has no ``render_mode``, which
      SuperSuit needs);
    - a ``ValueError`` naming the argument for a negative or non-integer ``agent_obsk``, too few
      ``local_categories`` for ``agent_obsk``, and categories given as a string.

    :param scenario: Gymnasium-Robotics scenario (``"Ant"``, ``"Humanoid"``, ``"ManySegmentSwimmer"``, ...)
    :param agent_conf: its partition (``"4x2"``, ``"9|8"``, ...), or ``None`` for one agent
    :param agent_obsk: graph distance of the joints an agent observes (``None``: one agent)
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param local_categories: what is observed at each distance (Gymnasium-Robotics' default if ``None``)
    :param global_categories: what is observed of the global nodes (default ``("qpos", "qvel")``)
    :param kwargs: Gymnasium-Robotics' other arguments (``agent_factorization``, ``gym_env``) and the
        single-agent env's (``max_episode_steps``, ``xml_file``, ...)
    """

    # set by Gymnasium-Robotics' __init__ (the single-agent env, which ours wraps in _RememberObservation)
    single_agent_env: Any
    metadata: dict[str, Any]
    agents: list[str]
    observation_builder: ObservationBuilder | None = None
    observation_fallback_reason: str | None = None
    single_agent_step: Callable[[np.ndarray], tuple] | None = None
    single_agent_step_fallback_reason: str | None = None

    def __init__(
        self,
        scenario: str,
        agent_conf: str | None,
        agent_obsk: int | None = 1,
        render_mode: str | None = None,
        local_categories: Sequence[Sequence[str]] | None = None,
        global_categories: Sequence[str] | None = None,
        **kwargs: Any,
    ):
        _check_arguments(agent_conf, agent_obsk, local_categories, global_categories)
        super().__init__(
            scenario,
            agent_conf,
            agent_obsk=agent_obsk,
            local_categories=local_categories,
            global_categories=global_categories,
            render_mode=render_mode,
            **kwargs,
        )
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": self.single_agent_env.metadata.get("render_fps", 30)}
        self._mujoco_env = self.single_agent_env.unwrapped
        self._state_from_step = _returns_its_own_observation(self.single_agent_env) and render_mode != "human"
        self.single_agent_step, self.single_agent_step_fallback_reason = fast_single_agent_step(self.single_agent_env)
        self.single_agent_env = _RememberObservation(self.single_agent_env)
        self.single_agent_env.last_observation = self._mujoco_env._get_obs()
        self._n_global_actions = int(self.single_agent_env.action_space.shape[0])
        self._action_ids: list[np.ndarray] | None = None
        self._padded_step_direct = False  # step_padded through step (single agent, or an override)
        self._padded_action_indices: dict[int, np.ndarray] = {}
        self._agent_action_sizes = [(agent, self.action_space(agent).shape[0]) for agent in self.possible_agents]
        self._agent_observation_sizes = [(agent, self.observation_space(agent).shape[0]) for agent in self.possible_agents]
        if self.agent_obsk is not None:
            self._action_ids = [
                np.array([node.act_ids for node in part], dtype=np.int64) for part in self.agent_action_partitions
            ]
            every_id = np.concatenate(self._action_ids)
            if not np.array_equal(np.sort(every_id), np.arange(self._n_global_actions)):
                raise ValueError(f"The {scenario} partition {agent_conf!r} does not assign every action exactly once.")
            # the agents' actions concatenated in agent order, taken in this order, are the global action
            self._action_order: np.ndarray | None = np.argsort(every_id)
            if np.array_equal(self._action_order, np.arange(self._n_global_actions)):
                self._action_order = None  # the agents' actions concatenated are the global action already
            self._action_lengths = [(agent, len(ids)) for agent, ids in zip(self.possible_agents, self._action_ids)]
            self._action_sizes = [len(ids) for ids in self._action_ids]
            self._padded_step_direct = all(getattr(type(self), name) is getattr(MaMuJoCoEnv, name) for name in _STEP_METHODS)
            try:
                self.observation_builder = ObservationBuilder(self)
            except Inexpressible as error:
                self._fall_back(str(error))

    def _fall_back(self, reason: str) -> None:
        self.observation_builder = None
        self.observation_fallback_reason = reason
        warnings.warn(
            f"MaMuJoCo observations use Gymnasium-Robotics' build_obs (slower): {reason}.", RuntimeWarning, stacklevel=3
        )

    def state(self) -> np.ndarray:
        if self._state_from_step:
            return self.single_agent_env.last_observation.copy()
        return self._mujoco_env._get_obs()

    def _get_obs(self) -> dict[str, np.ndarray]:
        if self.agent_obsk is None:  # one agent, observing the single-agent env's observation
            return {self.possible_agents[0]: self.state()}
        if self.observation_builder is not None:
            try:
                return self.observation_builder.observe()
            except Inexpressible as error:  # a computed piece changed its length since the env was built
                self._fall_back(str(error))
        return super()._get_obs()

    def _step_single_agent_env(self, action: np.ndarray) -> tuple[Any, Any, Any, dict]:
        """The single-agent env's step (the fast one where there is one); its reward, ends and info."""
        fast_step = self.single_agent_step
        if fast_step is None:
            _, reward, terminated, truncated, info = self.single_agent_env.step(action)
        else:
            observation, reward, terminated, truncated, info = fast_step(action)
            self.single_agent_env.last_observation = observation
        return reward, terminated, truncated, info

    def _agent_dicts(self, reward: Any, terminated: Any, truncated: Any, info: dict) -> tuple[dict, dict, dict, dict]:
        agents = self.possible_agents
        rewards = dict.fromkeys(agents, reward)
        terminations = dict.fromkeys(agents, terminated)
        truncations = dict.fromkeys(agents, truncated)
        infos = dict.fromkeys(agents, info)  # one dict shared by all agents, as in the original
        if terminated or truncated:
            self.agents = []
        return rewards, terminations, truncations, infos

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        """Gymnasium-Robotics' ``step``: every agent gets the single-agent env's reward, ends and info dict."""
        reward, terminated, truncated, info = self._step_single_agent_env(self.map_local_actions_to_global_action(actions))
        return self._get_obs(), *self._agent_dicts(reward, terminated, truncated, info)

    def step_padded(self, action_rows: np.ndarray, observation_rows: np.ndarray) -> tuple[dict, dict, dict, dict]:
        """:meth:`step` for a vector env that keeps the agents in padded rows (``ParallelEnvCopies``).

        The same step as ``step({agent_k: action_rows[k, :n_k]})`` (``n_k`` the size of agent ``k``'s action),
        with agent ``k``'s observation written into ``observation_rows[k, :m_k]`` and zeros into the rest of its
        row (cast to the rows' dtype) instead of returned in a dict: the global action is one take from the
        rows, the observations one gather into them. A subclass that overrides ``step``,
        ``map_local_actions_to_global_action`` or ``_get_obs`` gets exactly those, through ``step``.

        :param action_rows: ``(n_agents, width)``, agent ``k``'s action in the first ``n_k`` entries of row ``k``
        :param observation_rows: ``(n_agents, width)``, written in place (``width`` at least every ``m_k``)
        :return: the rewards, terminations, truncations and infos of :meth:`step`
        """
        if not self._padded_step_is_step():
            actions = {agent: action_rows[k, :n] for k, (agent, n) in enumerate(self._agent_action_sizes)}
            observations, *ends = self.step(actions)
            self._write_rows(observations, observation_rows)
            return tuple(ends)  # type: ignore[return-value]
        width = action_rows.shape[1]
        index = self._padded_action_indices.get(width)
        if index is None:
            index = self._padded_action_indices[width] = self._padded_action_index(width)
        reward, terminated, truncated, info = self._step_single_agent_env(action_rows.take(index).astype(np.float64))
        builder = self.observation_builder
        if builder is not None:
            try:
                builder.observe_rows(observation_rows)
            except Inexpressible as error:  # a computed piece changed its length since the env was built
                self._fall_back(str(error))
                builder = None
        if builder is None:
            self._write_rows(self._get_obs(), observation_rows)
        return self._agent_dicts(reward, terminated, truncated, info)

    def _padded_step_is_step(self) -> bool:
        """Whether :meth:`step_padded`'s own path is what ``step`` does (no override, one agent per action part)."""
        return self._padded_step_direct and not (self.__dict__.keys() & _STEP_METHODS)

    def _padded_action_index(self, width: int) -> np.ndarray:
        """Where each global action entry is in the flattened action rows of ``width`` entries."""
        index = np.empty(self._n_global_actions, dtype=np.intp)
        for k, ids in enumerate(self._action_ids or ()):
            if len(ids) > width:
                raise ValueError(f"action rows of width {width} cannot hold agent {k}'s {len(ids)} actions.")
            index[ids] = k * width + np.arange(len(ids))
        return index

    def _write_rows(self, observations: dict[str, np.ndarray], rows: np.ndarray) -> None:
        """``observations`` into ``rows``, zero-padded (as the per-copy pass writes a dict of them)."""
        for k, (agent, size) in enumerate(self._agent_observation_sizes):
            observation = observations.get(agent)
            if observation is None:  # an agent without an observation: a zero row, as the pass gives it
                rows[k] = 0
            else:
                rows[k, :size] = observation
                rows[k, size:] = 0

    def map_local_actions_to_global_action(self, actions: dict[str, np.ndarray]) -> np.ndarray:
        if self._action_ids is None:
            return super().map_local_actions_to_global_action(actions)
        parts = [actions[agent] for agent in self.possible_agents]
        try:
            if list(map(len, parts)) == self._action_sizes:
                global_action = np.concatenate(parts, dtype=np.float64)
                return global_action if self._action_order is None else global_action.take(self._action_order)
        except (TypeError, ValueError):  # scalars, mixed shapes: the general path says what is wrong
            pass
        global_action = np.empty(self._n_global_actions, dtype=np.float64)  # the original's loop, minus its NaN checks
        for (agent, n), ids in zip(self._action_lengths, self._action_ids):
            action = actions[agent]
            for i in range(n):
                global_action[ids[i]] = action[i]
        return global_action
