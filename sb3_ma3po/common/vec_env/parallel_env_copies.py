"""Env copies of a PettingZoo ``ParallelEnv`` as one vector env with a row per (copy, agent).

:class:`ParallelEnvCopies` does what SuperSuit's ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` do
(same row layout, same auto-reset, same ``terminal_observation``), fixes what they get wrong for
centralised training (``docs/algorithm.md``, §SuperSuit and SB3), and does it in one pass over
the agents instead of three layers:

- unequal agent spaces are padded in place (:mod:`sb3_ma3po.common.vec_env.padding`), no AEC round trip, and
  the padded action dimensions are cut off before the env sees them;
- every row gets its own ``info`` dict (MaMuJoCo hands one shared dict to all agents, so SuperSuit's
  ``terminal_observation`` was the last agent's for everybody);
- time limits are marked with ``info["TimeLimit.truncated"]`` so SB3 bootstraps them;
- the global state travels with the observations, so it stays in step after auto-resets and across
  subprocesses (which only pass infos along): ``info["state"]`` on the first row of each copy after every
  reset and step, ``info["terminal_state"]`` on every row of a copy whose episode just ended;
- team-level episode statistics, ``info["episode"] = {"r", "l", "t"}`` once per episode on the copy's first
  row, so SB3's ``rollout/ep_rew_mean`` is the team return, not ``n_agents`` copies of it;
- agents that leave mid-episode are handled like SuperSuit's ``black_death_v3``: zero observation, zero
  reward, not done, until the whole episode ends;
- copy ``c`` of ``reset(seed=s)`` is seeded with ``s + c``;
- an env whose class has ``step_padded(action_rows, observation_rows)`` (:class:`~sb3_ma3po.envs.mamujoco_env.MaMuJoCoEnv`)
  is stepped with its copy's rows of the action array and writes its observations into its rows of the
  observation array (zero-padded) itself, while every agent is in the episode: no dict of per-agent action
  views to build, no per-agent observation to copy; ``step_padded`` is looked up on the env's class, so a
  wrapper that forwards unknown attributes to the env inside is stepped through its own ``step``.

The team reward of a step is the mean of the agents' rewards (agents that left count as zero): the shared
reward itself in cooperative envs (MaMuJoCo, predator-prey).

It follows the vector-env protocol of SuperSuit's workers (``observation_space`` / ``action_space`` are
the per-row spaces, ``step`` returns ``obs, rewards, terminations, truncations, infos``);
:class:`~sb3_ma3po.common.vec_env.subproc.SubprocessCopies` runs one per worker process. The envs are built
lazily from a factory and never pickled.

Why not SuperSuit's own layers: measured on MaMuJoCo Hopper 3x1 (``scripts/bench_envs.py``), its
``MarkovVectorEnv`` costs ~28 µs and its in-process ``ConcatVecEnv`` ~21 µs per joint step against an env
step of ~155 µs, which alone caps throughput at ~0.72x of the raw env. Per joint step this pass costs a few
µs on MaMuJoCo (the per-copy loop, the rewards, one shallow info copy per row, the state's float32 copy),
about half of what it cost with dicts of per-agent arrays (11-15 µs on Hopper, Ant and Humanoid).
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Container, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from sb3_ma3po.common.vec_env.padding import AgentPadding

ParallelEnvFactory = Callable[[], ParallelEnv]
# Where the global state comes from: the env's state() if it has one ("auto"), always ("env"), or the agents'
# own observations concatenated ("observations").
GLOBAL_STATES = ("auto", "env", "observations")


def _state_space_of(env: ParallelEnv) -> spaces.Box | None:
    """The env's own global-state space (flattened, float32), or ``None`` if it has no ``state()``."""
    space = getattr(env, "state_space", None)
    if isinstance(space, spaces.Box):
        return spaces.Box(-np.inf, np.inf, shape=(int(np.prod(space.shape)),), dtype=np.float32)
    try:
        env.reset(seed=0)  # some envs compute their state only after a reset
        state = np.asarray(env.state())
    except (NotImplementedError, AttributeError):
        return None
    return spaces.Box(-np.inf, np.inf, shape=(state.size,), dtype=np.float32)


class ParallelEnvCopies:
    """``n_envs`` copies of a cooperative parallel env; row ``c * n_agents + k`` is agent ``k`` of copy ``c``.

    :param env_fn: builds one PettingZoo ``ParallelEnv``
    :param n_envs: number of env copies (0 builds none: a template that only knows the spaces)
    :param probe: an env already built by ``env_fn``; it reads the spaces and becomes copy 0
    :param global_state: ``"auto"`` (``env.state()`` if the env has one, else the agents' observations
        concatenated), ``"env"`` (``env.state()``; an error if there is none) or ``"observations"``
    """

    def __init__(
        self, env_fn: ParallelEnvFactory, n_envs: int, probe: ParallelEnv | None = None, global_state: str = "auto"
    ) -> None:
        if global_state not in GLOBAL_STATES:
            raise ValueError(f"global_state must be one of {GLOBAL_STATES}, got {global_state!r}.")
        self._env_fn = env_fn
        env = env_fn() if probe is None else probe
        if not isinstance(env, ParallelEnv):
            raise TypeError(
                f"The env factory returned {type(env).__name__}, expected a pettingzoo.ParallelEnv "
                "(convert an AEC env with pettingzoo.utils.conversions.aec_to_parallel)."
            )
        names = list(env.possible_agents)
        if not names:
            raise ValueError("The env has no agents (possible_agents is empty).")
        self.padding = AgentPadding.from_spaces(
            names, [env.observation_space(a) for a in names], [env.action_space(a) for a in names]
        )
        self.possible_agents = names
        self.n_agents = len(names)
        self.n_envs = int(n_envs)
        self.num_envs = self.n_envs * self.n_agents
        self.observation_space = self.padding.observation_space
        self.action_space = self.padding.action_space
        self.metadata = dict(getattr(env, "metadata", None) or {})
        self.render_mode = getattr(env, "render_mode", None)
        env_state_space = None if global_state == "observations" else _state_space_of(env)
        if global_state == "env" and env_state_space is None:
            raise ValueError(
                f"global_state='env' but {type(env).__name__} has no state(); use 'auto' or 'observations' (the agents' "
                "observations concatenated)."
            )
        self._use_env_state = env_state_space is not None
        self.state_space = env_state_space or spaces.Box(
            -np.inf, np.inf, shape=(sum(self.padding.obs_dims),), dtype=np.float32
        )
        self.reset_infos: list[dict] = [{} for _ in range(self.num_envs)]
        self._observation_mask = self.padding.observation_mask
        self._envs: list[ParallelEnv] | None = None
        self._probe: ParallelEnv | None = env if self.n_envs > 0 else None
        if self._probe is None:
            env.close()
        # the last state each copy's env gave (the fallback when its state() raises once agents have left)
        self._last_states = [np.zeros(self.state_space.shape[0], dtype=np.float32) for _ in range(self.n_envs)]
        self._warned_stale_state = False
        self._returns = [0.0] * self.n_envs  # the team return (float64 sums) and length of each copy's episode
        self._lengths = [0] * self.n_envs
        # per-agent constants of the step loop (C-level map over them instead of Python loops per agent)
        self._zero_rewards = [0.0] * self.n_agents
        self._no_infos = [()] * self.n_agents
        self._t_start = time.time()

    # --- lazily built envs, never pickled -----------------------------------------------------------
    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        state["_envs"] = None
        state["_probe"] = None
        return state

    @property
    def envs(self) -> list[ParallelEnv]:
        """The env copies (built on first use)."""
        if self._envs is None:
            first = [self._probe] if self._probe is not None else []
            self._envs = first + [self._env_fn() for _ in range(self.n_envs - len(first))]
            self._probe = None
            for env in self._envs:
                if list(env.possible_agents) != self.possible_agents:
                    raise RuntimeError(f"The env factory built agents {env.possible_agents}, expected {self.possible_agents}.")
            # envs whose class steps from and observes into padded rows (MaMuJoCoEnv.step_padded); looked up on the
            # class, so that a wrapper forwarding unknown attributes to the env it wraps is stepped as itself
            self._steps_padded = [callable(getattr(type(env), "step_padded", None)) for env in self._envs]
            self._t_start = time.time()
        return self._envs

    # --- the global state ---------------------------------------------------------------------------
    def _state(self, c: int, env: ParallelEnv, rows: np.ndarray) -> np.ndarray:
        """Copy ``c``'s global state: ``env.state()`` where the env has it, else the agents' own observation
        entries concatenated.

        Some envs cannot give their state once an agent has left or the episode is over (SISL's multiwalker
        destroys a fallen walker's bodies, and its ``state()`` then raises). There, and only there, the copy
        keeps the last state the env gave (and a warning says so once): a ``terminal_state`` is then the state
        before the episode's last step, and the states of a team playing on after a departure stay frozen —
        ``global_state="observations"`` avoids both.
        """
        if not self._use_env_state:
            return rows[self._observation_mask]
        try:
            state = np.array(env.state(), dtype=np.float32)  # a copy: never the env's own buffer
            if state.ndim != 1:
                state = state.ravel()
        except Exception as error:
            if len(env.agents) == self.n_agents:  # every agent is in the episode: a real failure of the env
                raise
            if not self._warned_stale_state:
                self._warned_stale_state = True
                warnings.warn(
                    f"{type(env).__name__}.state() raised {type(error).__name__}: {error} once agents had left its "
                    "episode; the global state stays at the last one it gave until the episode ends. Pass "
                    "global_state='observations' to make_ma_vec_env to use the agents' observations instead.",
                    stacklevel=2,
                )
            return self._last_states[c].copy()
        self._last_states[c] = state  # the fallback above hands out copies of it
        return state

    # --- reset and step -----------------------------------------------------------------------------
    def reset(
        self, seed: int | Sequence[int | None] | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, list[dict]]:
        """Reset every copy; copy ``c`` gets ``seed + c`` (or ``seed[c]`` for a list of seeds)."""
        envs = self.envs
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + c for c in range(self.n_envs)]
        else:
            seeds = list(seed)
        n = self.n_agents
        obs = np.zeros((self.num_envs, self.padding.obs_dim), dtype=np.float32)
        infos: list[dict] = []
        for c, env in enumerate(envs):
            observations, env_infos = env.reset(seed=seeds[c], options=options)
            rows = obs[c * n : (c + 1) * n]
            self.padding.write_observations(observations, rows)
            copy_infos = [dict(env_infos.get(a, ())) for a in self.possible_agents]
            copy_infos[0]["state"] = self._state(c, env, rows)
            infos.extend(copy_infos)
        self._returns = [0.0] * self.n_envs
        self._lengths = [0] * self.n_envs
        self.reset_infos = infos
        return obs, infos

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """Step every copy with its agents' rows of ``actions``; auto-reset the copies whose episode ended.

        One pass over the copies. A copy with ``step_padded`` and every agent in the episode gets its rows of
        ``actions`` and writes its rows of the observations; any other gets a dict of per-agent action views
        and its observations are copied into its rows. The rewards and the per-row info copies go through
        ``map`` over precomputed per-agent lists, the rewards become float32 in one conversion at the end.
        """
        n, n_envs = self.n_agents, self.n_envs
        actions = self.padding.env_actions(np.asarray(actions).reshape(n_envs, n, -1))  # own bounds (if they differ)
        names = self.possible_agents
        obs = np.zeros((self.num_envs, self.padding.obs_dim), dtype=np.float32)
        terminations = np.zeros(self.num_envs, dtype=bool)
        truncations = np.zeros(self.num_envs, dtype=bool)
        infos: list[dict] = []
        all_rewards: list[Any] = []
        returns, lengths = self._returns, self._lengths
        padding = self.padding
        zero_rewards, no_infos = self._zero_rewards, self._no_infos
        envs = self.envs
        copies = zip(envs, self._steps_padded, actions, obs.reshape(n_envs, n, -1))
        for c, (env, steps_padded, copy_actions, rows) in enumerate(copies):
            agents = env.agents
            if agents == names and steps_padded:  # the env reads its actions from and writes its observations into rows
                env_rewards, env_terms, env_truncs, env_infos = env.step_padded(copy_actions, rows)
                observations: Container[str] = names
            else:  # a dict of per-agent action views, padding cut off; observations written into the rows
                env_actions = padding.agent_actions(copy_actions, None if agents == names else agents)
                env_observations, env_rewards, env_terms, env_truncs, env_infos = env.step(env_actions)
                padding.write_observations(env_observations, rows)  # an agent that left keeps a zero row (black death)
                observations = env_observations
            copy_rewards = list(map(env_rewards.get, names, zero_rewards))
            all_rewards += copy_rewards
            returns[c] += float(sum(copy_rewards) / n)  # as a float64 accumulator adds it
            lengths[c] += 1
            copy_infos = list(map(dict, map(env_infos.get, names, no_infos)))  # one dict per row
            if env.agents:  # black death: an agent that is done while its team plays on stays "not done"
                copy_infos[0]["state"] = self._state(c, env, rows)
            else:
                self._end_episode(c, env, rows, observations, env_terms, env_truncs, copy_infos, terminations, truncations)
            infos += copy_infos
        return obs, self._reward_array(all_rewards), terminations, truncations, infos

    def _reward_array(self, rewards: list[Any]) -> np.ndarray:
        """The rows' rewards as float32, each converted as assigning it to a float32 array entry does."""
        try:
            array = np.array(rewards, dtype=np.float32)
            if array.shape == (self.num_envs,):
                return array
        except (TypeError, ValueError):
            pass
        array = np.zeros(self.num_envs, dtype=np.float32)  # rewards that are not plain scalars (e.g. 1-element arrays)
        for row, reward in enumerate(rewards):
            array[row] = reward
        return array

    def _end_episode(
        self,
        c: int,
        env: ParallelEnv,
        rows: np.ndarray,
        observations: Container[str],
        env_terms: dict,
        env_truncs: dict,
        copy_infos: list[dict],
        terminations: np.ndarray,
        truncations: np.ndarray,
    ) -> None:
        """Mark the copy's rows done, attach the terminal data, auto-reset, write the new first observations."""
        first = c * self.n_agents
        terminal_state = self._state(c, env, rows)
        for k, name in enumerate(self.possible_agents):
            # Agents that left earlier ended by termination; the others report what the env said.
            terminated = bool(env_terms.get(name, name not in observations))
            truncated = bool(env_truncs.get(name, False))
            terminations[first + k] = terminated
            truncations[first + k] = truncated
            info = copy_infos[k]
            info["terminal_observation"] = rows[k].copy()
            info["TimeLimit.truncated"] = truncated and not terminated
            info["terminal_state"] = terminal_state
        copy_infos[0]["episode"] = {
            "r": float(self._returns[c]),
            "l": self._lengths[c],
            "t": round(time.time() - self._t_start, 6),
        }
        self._returns[c] = 0.0
        self._lengths[c] = 0
        new_observations, reset_infos = env.reset()
        rows[:] = 0.0
        self.padding.write_observations(new_observations, rows)
        copy_infos[0]["state"] = self._state(c, env, rows)
        for k, name in enumerate(self.possible_agents):
            self.reset_infos[first + k] = dict(reset_infos.get(name, ()))

    # --- SuperSuit worker protocol ------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        return self.step(self._actions)

    def render(self, copy: int = 0) -> Any:
        return self.envs[copy].render()

    def env_is_wrapped(self, wrapper_class: type) -> list[bool]:
        return [False] * self.num_envs

    def close(self) -> None:
        for env in self._envs or ([self._probe] if self._probe is not None else []):
            env.close()
        self._envs = None
        self._probe = None
