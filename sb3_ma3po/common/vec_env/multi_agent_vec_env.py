"""The multi-agent SB3 ``VecEnv``: cooperative PettingZoo parallel envs, one row per (env copy, agent)."""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from typing import Any, cast

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn, tile_images

from sb3_ma3po.common.utils import check_bool, check_positive_integer, is_integer
from sb3_ma3po.common.vec_env.indexing import copy_of_row, first_row_of_copy, rows_to_copies
from sb3_ma3po.common.vec_env.padding import AgentPadding
from sb3_ma3po.common.vec_env.parallel_env_copies import ParallelEnvCopies
from sb3_ma3po.common.vec_env.subproc import SubprocessCopies
from sb3_ma3po.envs.wrappers import DelayedReward, StateObservation

# Attributes that are the same in every copy, answered from the template (also in subprocess mode).
_STATIC_ATTRIBUTES = ("render_mode", "metadata", "possible_agents", "state_space", "padding")


class MultiAgentVecEnv(VecEnv):
    """An SB3 ``VecEnv`` over ``n_envs`` copies of a cooperative multi-agent env, one row per (copy, agent).

    Build it with :func:`make_ma_vec_env`. Row ``i`` is env copy ``i // n_agents``, agent ``i % n_agents``
    (SuperSuit's layout; see :mod:`sb3_ma3po.common.vec_env.indexing`), so ``num_envs == n_envs * n_agents`` and
    any SB3 algorithm sees one single-agent env per row (parameter-shared independent learning). On top of
    that it gives a centralised critic what it needs:

    - :attr:`states`: the current global states ``(n_envs, state_dim)``, in step with the observations
      (also right after an auto-reset, and in subprocess mode); :attr:`state_space`;
    - ``infos[i]["terminal_state"]``: the global state at the end of a finished episode (every row of the
      copy), next to SB3's per-agent ``infos[i]["terminal_observation"]``;
    - ``infos[i]["TimeLimit.truncated"]`` at time limits, so truncated episodes are bootstrapped;
    - ``infos[first_row]["episode"]``: the team return and length, once per finished episode per copy;
    - :attr:`action_mask` / :attr:`observation_mask`: which dimensions of the common padded spaces belong
      to each agent (padded action dimensions never reach the env);
    - :meth:`seed` / ``reset(seed=...)``: copy ``c`` is seeded with ``seed + c``.

    :param vec: the copies: a :class:`ParallelEnvCopies` (in process) or a :class:`SubprocessCopies` (worker
        processes)
    :param template: a :class:`ParallelEnvCopies` of the same env, for the spaces
    :param n_envs: number of env copies
    :param env_id: the registered id it was built from, if any
    """

    def __init__(
        self, vec: ParallelEnvCopies | SubprocessCopies, template: ParallelEnvCopies, n_envs: int, env_id: str | None = None
    ):
        self._vec = vec
        self._template = template
        self._multiprocess = isinstance(vec, SubprocessCopies)
        self.padding: AgentPadding = template.padding
        self.n_envs = n_envs
        self.n_agents = self.padding.n_agents
        self.agent_names: tuple[str, ...] = self.padding.agent_names
        self.state_space: spaces.Box = template.state_space
        self.env_id = env_id
        self.states = np.zeros((n_envs, self.state_dim), dtype=np.float32)
        self._actions: np.ndarray | None = None
        super().__init__(n_envs * self.n_agents, self.padding.observation_space, self.padding.action_space)
        if self.render_mode == "rgb_array":
            self.metadata["render_fps"] = template.metadata.get("render_fps", 30)

    # --- sizes and masks ----------------------------------------------------------------------------
    @property
    def state_dim(self) -> int:
        return int(self.state_space.shape[0])

    @property
    def action_mask(self) -> np.ndarray:
        """``(n_agents, act_dim)`` bool, ``False`` on padded action dimensions."""
        return self.padding.action_mask

    @property
    def observation_mask(self) -> np.ndarray:
        """``(n_agents, obs_dim)`` bool, ``False`` on padded observation entries."""
        return self.padding.observation_mask

    def team_rewards(self, rewards: np.ndarray) -> np.ndarray:
        """The team reward of each copy, ``(n_envs,)``, from the per-row rewards of a step (their mean)."""
        return rows_to_copies(rewards, self.n_agents).mean(axis=1)

    def __repr__(self) -> str:
        return (
            f"MultiAgentVecEnv({self.env_id or 'custom'!r}, n_envs={self.n_envs}, n_agents={self.n_agents}, "
            f"obs_dim={self.padding.obs_dim}, act_dim={self.padding.act_dim}, state_dim={self.state_dim}, "
            f"multiprocess={self._multiprocess})"
        )

    # --- seeding and reset --------------------------------------------------------------------------
    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next reset: env copy ``c`` gets ``seed + c`` (every row of the copy reports it)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max - self.n_envs, dtype=np.uint32))
        self._seeds = [int(seed) + copy_of_row(row, self.n_agents) for row in range(self.num_envs)]
        return self._seeds

    def reset(self, seed: int | None = None, options: dict | None = None) -> VecEnvObs:
        """Reset every copy (seeded by the last :meth:`seed` call, or by ``seed`` if given)."""
        if seed is not None:
            self.seed(seed)
        if options is not None:
            self.set_options(options)
        first_rows = [first_row_of_copy(c, self.n_agents) for c in range(self.n_envs)]
        seeds = [self._seeds[row] for row in first_rows]
        options_ = self._options[0] or None
        obs, infos = self._vec.reset(seed=seeds, options=options_)
        self._reset_seeds()
        self._reset_options()
        self._read_states(infos)
        self.reset_infos = infos
        return obs

    def _read_states(self, infos: list[dict]) -> None:
        states = np.empty_like(self.states)
        for c in range(self.n_envs):
            states[c] = infos[first_row_of_copy(c, self.n_agents)].pop("state")
        self.states = states

    # --- stepping -----------------------------------------------------------------------------------
    def _check_actions(self, actions: np.ndarray) -> np.ndarray:
        """``actions`` as an ``(num_envs, act_dim)`` array; a ``ValueError`` saying what is wrong otherwise."""
        actions = np.asarray(actions)
        expected = (self.num_envs, self.padding.act_dim)
        if actions.shape != expected:
            raise ValueError(
                f"actions must have shape (num_envs, act_dim) = {expected}: one row per (env copy, agent), "
                f"row i = copy i // {self.n_agents}, agent i % {self.n_agents}; got shape {actions.shape}."
            )
        finite = np.isfinite(actions)
        if not finite.all():
            rows = np.flatnonzero(~finite.all(axis=1))
            raise ValueError(f"actions must be finite; rows {rows.tolist()} hold NaN or inf: {actions[rows].tolist()}.")
        return actions

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self._check_actions(actions)

    def step_wait(self) -> VecEnvStepReturn:
        assert self._actions is not None  # set by step_async
        obs, rewards, terminations, truncations, infos = self._vec.step(self._actions)
        for row in np.flatnonzero(terminations | truncations):  # SB3 keeps auto-reset infos in reset_infos
            self.reset_infos[row] = self._vec.reset_infos[row]
        self._read_states(infos)
        return obs, rewards, terminations | truncations, infos

    # --- attribute access per copy ------------------------------------------------------------------
    def _copies_of(self, indices: VecEnvIndices) -> tuple[list[int], list[int]]:
        rows = list(self._get_indices(indices))
        return rows, sorted({copy_of_row(row, self.n_agents) for row in rows})

    def _copy_env(self, copy: int) -> ParallelEnv:
        if self._multiprocess:
            raise AttributeError(
                "Per-copy attributes and methods are not reachable in subprocess mode (num_cpus > 1); "
                "build the env with num_cpus=0 to use get_attr / set_attr / env_method."
            )
        assert isinstance(self._vec, ParallelEnvCopies)  # in process
        return self._vec.envs[copy]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Attribute of each row's env copy (rows of one copy share it)."""
        rows, copies = self._copies_of(indices)
        if attr_name in _STATIC_ATTRIBUTES:
            return [getattr(self._template, attr_name) for _ in rows]
        values = {c: getattr(self._copy_env(c), attr_name) for c in copies}
        return [values[copy_of_row(row, self.n_agents)] for row in rows]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute on each addressed env copy (once per copy)."""
        for c in self._copies_of(indices)[1]:
            setattr(self._copy_env(c), attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Call a method once per addressed env copy; every row of the copy gets its result."""
        rows, copies = self._copies_of(indices)
        results = {c: getattr(self._copy_env(c), method_name)(*method_args, **method_kwargs) for c in copies}
        return [results[copy_of_row(row, self.n_agents)] for row in rows]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    # --- rendering ----------------------------------------------------------------------------------
    def get_images(self) -> Sequence[np.ndarray | None]:
        """One frame per env copy (not per row: the agents of a copy share one scene)."""
        if self._multiprocess:
            assert isinstance(self._vec, SubprocessCopies)  # in subprocess mode
            return self._vec.render_all()
        return [self._vec.render(c) for c in range(self.n_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The frame of the single copy, or the copies' frames tiled (``rgb_array`` envs)."""
        if (mode or self.render_mode) != "rgb_array" or self.render_mode != "rgb_array":
            return super().render(mode)
        images = self.get_images()
        # (frames of rgb_array envs: arrays, which VecEnv's type of get_images does not say)
        return images[0] if len(images) == 1 else tile_images(cast("Sequence[np.ndarray]", images))

    def close(self) -> None:
        self._vec.close()


def find_ma_vec_env(env: VecEnv) -> MultiAgentVecEnv:
    """The :class:`MultiAgentVecEnv` inside ``env`` (which may be wrapped, e.g. by ``VecNormalize``)."""
    current: Any = env
    while not isinstance(current, MultiAgentVecEnv):
        if isinstance(current, VecMonitor):  # its statistics would silently be per agent
            raise ValueError(
                "VecMonitor counts every agent's row as an episode of its own (n_agents 'episodes' per team episode, "
                "each with one agent's reward sum), so ep_rew_mean and evaluations would be per agent. The "
                "multi-agent env reports team episodes itself (info['episode'], once per env copy), which the "
                "algorithms, EvalCallback and sb3_ma3po.evaluate_policy read: drop the VecMonitor. For a monitor file "
                "of team episodes, wrap the env in sb3_ma3po.MultiAgentMonitor(env, filename)."
            )
        if not isinstance(current, VecEnvWrapper):
            raise TypeError(
                f"{type(env).__name__} is not a multi-agent env: build it with sb3_ma3po.make_ma_vec_env "
                "(it may be wrapped, e.g. in VecNormalize)."
            )
        current = current.venv
    return current


def _worker_sizes(n_envs: int, n_workers: int) -> list[int]:
    """Env copies per worker process, as even as possible."""
    per_worker = -(-n_envs // n_workers)
    sizes: list[int] = []
    while sum(sizes) < n_envs:
        sizes.append(min(per_worker, n_envs - sum(sizes)))
    return sizes


def _wrapped_env(factory: Callable[[], ParallelEnv], observe_state: bool, reward_delay: int) -> ParallelEnv:
    """``factory()`` in the wrappers ``make_ma_vec_env``'s options ask for (picklable, for subprocesses)."""
    env = factory()
    if observe_state:
        env = StateObservation(env)
    if reward_delay != 1:
        env = DelayedReward(env, reward_delay)
    return env


def make_ma_vec_env(
    env: str | Callable[..., ParallelEnv],
    n_envs: int = 1,
    seed: int | None = None,
    num_cpus: int = 0,
    global_state: str = "auto",
    observe_state: bool = False,
    reward_delay: int = 1,
    env_kwargs: Mapping[str, Any] | None = None,
    **kwargs: Any,
) -> MultiAgentVecEnv:
    """Build a :class:`MultiAgentVecEnv` of ``n_envs`` copies of a cooperative multi-agent env.

    :param env: a registered id (``"MaMuJoCo-Hopper-3x1"``, ``"PredatorPrey-3a"``, see
        :func:`sb3_ma3po.envs.registered_env_ids`) or a callable returning a PettingZoo ``ParallelEnv``
        whose agents act in ``Box`` spaces
    :param n_envs: number of env copies (``num_envs`` of the result is ``n_envs * n_agents``)
    :param seed: seed of the first reset (copy ``c`` gets ``seed + c``); ``None`` for random
    :param num_cpus: 0 or 1 steps every copy in this process; more spreads the copies over that many
        processes, this one and ``num_cpus - 1`` workers (:class:`~sb3_ma3po.common.vec_env.subproc.SubprocessCopies`:
        the step's arrays in shared memory, infos only at episode ends)
    :param global_state: where :attr:`~MultiAgentVecEnv.states` come from: ``"auto"`` (the env's ``state()`` if
        it has one, else the agents' observations concatenated), ``"env"`` (``state()``, required) or
        ``"observations"`` (always the agents' observations, zeros for agents that left — for envs whose
        ``state()`` breaks once agents leave)
    :param observe_state: every agent observes the global state and its one-hot id instead of its own
        observation (HARL's MaMuJoCo setting; :class:`~sb3_ma3po.envs.wrappers.StateObservation`)
    :param reward_delay: pay the rewards every ``reward_delay`` steps and at the episode's end, episode sums
        unchanged (LIRPG's delayed-reward protocol; :class:`~sb3_ma3po.envs.wrappers.DelayedReward`); 1: as the env
    :param env_kwargs: a dict of keyword arguments for the env factory, as SB3's ``make_vec_env`` takes them
    :param kwargs: keyword arguments for the env factory too (e.g. ``agent_obsk=0``, ``view_radius=1.0``), merged
        with ``env_kwargs``
    :return: the vectorized env
    """
    from sb3_ma3po.envs.registry import make_parallel_env

    check_positive_integer("n_envs", n_envs, "the number of env copies")
    if not is_integer(num_cpus) or num_cpus < 0:
        raise ValueError(f"num_cpus must be a non-negative integer, got {num_cpus!r}.")
    if seed is not None and (not is_integer(seed) or not 0 <= seed <= 2**32 - n_envs):
        raise ValueError(f"seed must be None or an integer from 0 to 2**32 - n_envs (copy c gets seed + c), got {seed!r}.")
    observe_state = check_bool("observe_state", observe_state)
    n_envs, num_cpus = int(n_envs), int(num_cpus)
    if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
        raise ValueError(f"env_kwargs must be a dict of the env's keyword arguments or None, got {env_kwargs!r}.")
    both = sorted(set(env_kwargs or {}) & set(kwargs))
    if both:
        raise ValueError(f"{', '.join(both)} given both in env_kwargs and as keyword arguments: give each once.")
    env_kwargs = {**(env_kwargs or {}), **kwargs}
    if isinstance(env, str):
        env_id: str | None = env
        factory = functools.partial(make_parallel_env, env, **env_kwargs)
    elif callable(env):
        env_id = None
        factory = functools.partial(env, **env_kwargs)
    else:
        raise TypeError(f"env must be a registered env id or a callable returning a PettingZoo ParallelEnv, got {env!r}.")
    # before any env is built (True would pass `!= 1` unchecked and mean no delay)
    reward_delay = check_positive_integer("reward_delay", reward_delay, "steps between payments")
    if observe_state or reward_delay != 1:
        factory = functools.partial(_wrapped_env, factory, observe_state, reward_delay)
    probe = factory()  # unknown ids and bad spaces fail here, with the registry's / padding's message
    n_workers = min(num_cpus, n_envs)
    if n_workers <= 1:
        template = ParallelEnvCopies(factory, n_envs, probe=probe, global_state=global_state)
        vec: ParallelEnvCopies | SubprocessCopies = template
    else:
        template = ParallelEnvCopies(factory, 0, probe=probe, global_state=global_state)
        vec = SubprocessCopies(factory, _worker_sizes(n_envs, n_workers), template, global_state=global_state)
    vec_env = MultiAgentVecEnv(vec, template, n_envs, env_id=env_id)
    if seed is not None:
        vec_env.seed(seed)
    return vec_env
