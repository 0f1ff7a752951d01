"""A tiny cooperative PettingZoo env for tests: agents of different sizes, scripted departures, a record of actions.

It is a real ``ParallelEnv`` (no mocking): ``tests/`` use it where the thesis envs cannot show a case
(agents leaving mid-episode, a ``Discrete`` agent, an env without ``state()``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo.utils.env import ParallelEnv


class MultiAgentTestEnv(ParallelEnv):
    """Agent ``k`` observes ``obs_dims[k]`` numbers ``offset + t + k/10``, where ``offset`` is drawn at reset
    from the seeded RNG and ``t`` counts steps; every agent gets the team reward ``t``.

    :param obs_dims: observation size of each agent
    :param act_dims: action size of each agent (``Box(-1, 1)`` unless ``action_bounds`` says otherwise)
    :param episode_length: steps until the episode is truncated
    :param leave_at: ``{agent index: step}``: the agent terminates at that step and leaves the episode
    :param discrete_agent: index of an agent given a ``Discrete(3)`` action space instead (for error tests)
    :param with_state: whether ``state()`` exists (``[t, offset]``); if not it raises ``NotImplementedError``
    :param action_bounds: ``(low, high)`` of each agent's action space (scalars or one per dimension)
    """

    metadata = {"name": "team_test_env", "render_modes": []}  # noqa: RUF012

    def __init__(
        self,
        obs_dims: Sequence[int] = (3, 5),
        act_dims: Sequence[int] = (2, 1),
        episode_length: int = 4,
        leave_at: dict[int, int] | None = None,
        discrete_agent: int | None = None,
        with_state: bool = True,
        action_bounds: Sequence[tuple[float | Sequence[float], float | Sequence[float]]] | None = None,
    ) -> None:
        self.possible_agents = [f"agent_{k}" for k in range(len(obs_dims))]
        self.agents = self.possible_agents[:]
        self._obs_spaces = {a: spaces.Box(-np.inf, np.inf, (d,), np.float32) for a, d in zip(self.possible_agents, obs_dims)}
        bounds = action_bounds if action_bounds is not None else [(-1.0, 1.0)] * len(act_dims)
        self._act_spaces: dict[str, spaces.Space] = {
            a: spaces.Box(np.float32(low), np.float32(high), (d,), np.float32)  # type: ignore[arg-type]
            for a, d, (low, high) in zip(self.possible_agents, act_dims, bounds)
        }
        if discrete_agent is not None:
            self._act_spaces[self.possible_agents[discrete_agent]] = spaces.Discrete(3)
        self.episode_length = episode_length
        self.leave_at = {self.possible_agents[k]: step for k, step in (leave_at or {}).items()}
        self.with_state = with_state
        self.render_mode = None
        self.np_random, _ = seeding.np_random(None)
        self.received_actions: list[dict[str, np.ndarray]] = []
        self.pings = 0
        self._t = 0
        self._offset = 0.0

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_spaces[agent]

    def _observe(self, agent: str) -> np.ndarray:
        k = self.possible_agents.index(agent)
        return np.full(self._obs_spaces[agent].shape, self._offset + self._t + k / 10, dtype=np.float32)

    def state(self) -> np.ndarray:
        if not self.with_state:
            raise NotImplementedError("MultiAgentTestEnv(with_state=False) has no state()")
        return np.array([self._t, self._offset], dtype=np.float32)

    def ping(self) -> int:
        """Count calls (to check that a VecEnv calls a method once per env copy)."""
        self.pings += 1
        return self.pings

    def reset(self, seed: int | None = None, options: dict | None = None) -> tuple[dict, dict]:
        if seed is not None:
            self.np_random, _ = seeding.np_random(seed)
        self._offset = float(self.np_random.integers(0, 1000))
        self._t = 0
        self.agents = self.possible_agents[:]
        return {a: self._observe(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions: dict[str, np.ndarray]) -> tuple[dict, dict, dict, dict, dict]:
        for agent, action in actions.items():
            space = self._act_spaces[agent]
            if agent not in self.agents or not space.contains(np.asarray(action, dtype=space.dtype)):
                raise AssertionError(f"{agent} got action {action!r}, outside {space} or not in the episode")
        if set(actions) != set(self.agents):
            raise AssertionError(f"actions for {sorted(actions)}, agents in the episode are {self.agents}")
        self.received_actions.append({a: np.array(u) for a, u in actions.items()})
        self._t += 1
        leaving = [a for a in self.agents if self.leave_at.get(a) == self._t]
        truncated = self._t >= self.episode_length
        observations = {a: self._observe(a) for a in self.agents}
        rewards = {a: float(self._t) for a in self.agents}
        terminations = {a: a in leaving for a in self.agents}
        truncations = {a: truncated and a not in leaving for a in self.agents}
        infos = {a: {"t": self._t} for a in self.agents}
        self.agents = [] if truncated else [a for a in self.agents if a not in leaving]
        return observations, rewards, terminations, truncations, infos
