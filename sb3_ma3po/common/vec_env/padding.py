"""Padding of unequal agent spaces to one common ``Box`` — the only place that knows about padded dimensions.

Heterogeneous teams (MaMuJoCo Humanoid ``9|8``, Hopper ``3x1``) have agents whose observation and action
sizes differ. SB3 needs one observation and one action space for all rows of a ``VecEnv``, so both are
padded to the largest agent:

- observations get trailing zeros;
- actions get trailing dimensions that are **cut off before the environment sees them**, and that the
  policies mask out of log-probabilities and entropy (``action_mask``).

SuperSuit's ``pad_observations_v0`` / ``pad_action_space_v0`` do the same through a parallel→AEC→parallel
round trip that costs 2.8x throughput on Hopper 3x1 (``docs/algorithm.md``, §SuperSuit and SB3); this module
pads in place.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from operator import getitem

import numpy as np
from gymnasium import spaces


def check_box_spaces(agent_names: Sequence[str], agent_spaces: Sequence[spaces.Space], kind: str) -> None:
    """Raise a ``ValueError`` naming the first agent whose ``kind`` space is not a 1-D ``Box``."""
    for name, space in zip(agent_names, agent_spaces):
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            raise ValueError(
                f"Agent {name!r} has {kind} space {space}: sb3_ma3po supports continuous control only, "
                f"every agent's {kind} space must be a 1-D gymnasium.spaces.Box."
            )


@dataclass(frozen=True)
class AgentPadding:
    """How each agent's observation and action map into the common padded spaces.

    :param agent_names: the agents, in the env's ``possible_agents`` order
    :param obs_dims: each agent's own observation size
    :param act_dims: each agent's own action size
    :param observation_space: the common padded observation space (float32)
    :param action_space: the common padded action space (float32); padded dimensions take the widest
        bounds any agent has in that position, and ``[-1, 1]`` where no agent has one
    """

    agent_names: tuple[str, ...]
    obs_dims: tuple[int, ...]
    act_dims: tuple[int, ...]
    observation_space: spaces.Box
    action_space: spaces.Box

    @classmethod
    def from_spaces(
        cls,
        agent_names: Sequence[str],
        observation_spaces: Sequence[spaces.Space],
        action_spaces: Sequence[spaces.Space],
    ) -> AgentPadding:
        check_box_spaces(agent_names, action_spaces, "action")
        check_box_spaces(agent_names, observation_spaces, "observation")
        obs_dims = tuple(int(s.shape[0]) for s in observation_spaces)
        act_dims = tuple(int(s.shape[0]) for s in action_spaces)
        obs_low = np.full(max(obs_dims), np.inf, dtype=np.float64)
        obs_high = np.full(max(obs_dims), -np.inf, dtype=np.float64)
        act_low = np.full(max(act_dims), np.inf, dtype=np.float64)
        act_high = np.full(max(act_dims), -np.inf, dtype=np.float64)
        for space, dim in zip(observation_spaces, obs_dims):
            obs_low[:dim] = np.minimum(obs_low[:dim], space.low)
            obs_high[:dim] = np.maximum(obs_high[:dim], space.high)
        for space, dim in zip(action_spaces, act_dims):
            act_low[:dim] = np.minimum(act_low[:dim], space.low)
            act_high[:dim] = np.maximum(act_high[:dim], space.high)
        if min(obs_dims) < max(obs_dims):  # padded observation entries are zeros
            obs_low = np.minimum(obs_low, 0.0)
            obs_high = np.maximum(obs_high, 0.0)
        act_low[~np.isfinite(act_low)] = -1.0  # dims no agent has cannot occur; keep the space finite
        act_high[~np.isfinite(act_high)] = 1.0
        return cls(
            agent_names=tuple(agent_names),
            obs_dims=obs_dims,
            act_dims=act_dims,
            observation_space=spaces.Box(obs_low.astype(np.float32), obs_high.astype(np.float32), dtype=np.float32),
            action_space=spaces.Box(act_low.astype(np.float32), act_high.astype(np.float32), dtype=np.float32),
        )

    @property
    def n_agents(self) -> int:
        return len(self.agent_names)

    @property
    def obs_dim(self) -> int:
        return int(self.observation_space.shape[0])

    @property
    def act_dim(self) -> int:
        return int(self.action_space.shape[0])

    @property
    def action_mask(self) -> np.ndarray:
        """``(n_agents, act_dim)`` bool: ``True`` where the dimension is the agent's own, ``False`` if padded."""
        return np.arange(self.act_dim)[None, :] < np.asarray(self.act_dims)[:, None]

    @property
    def observation_mask(self) -> np.ndarray:
        """``(n_agents, obs_dim)`` bool: ``True`` where the entry is the agent's own observation."""
        return np.arange(self.obs_dim)[None, :] < np.asarray(self.obs_dims)[:, None]

    # --- per-agent dicts <-> padded rows ---------------------------------------------------------------
    def write_observations(self, observations: Mapping[str, np.ndarray], rows: np.ndarray) -> None:
        """Write one env copy's ``{agent: observation}`` into its ``(n_agents, obs_dim)`` rows, zero-padded.

        An agent missing from ``observations`` (one that left the episode) keeps its row as it is.
        """
        for row, name, cut in zip(rows, self.agent_names, self._observation_cuts):
            observation = observations.get(name)
            if observation is not None:
                row[cut] = observation

    def observation_rows(self, observations: Mapping[str, np.ndarray]) -> np.ndarray:
        """One env copy's ``{agent: observation}`` (every agent) as ``(n_agents, obs_dim)`` padded rows."""
        missing = set(self.agent_names) - set(observations)
        if missing:
            raise ValueError(f"Need an observation for every agent; missing {sorted(missing)}.")
        for name, dim in zip(self.agent_names, self.obs_dims):  # the slow path only: predict on a dict
            shape = np.shape(observations[name])
            if shape != (dim,):
                raise ValueError(
                    f"observation of agent {name!r}: expected shape ({dim},) (one env copy's, unpadded), got {shape}."
                )
        rows = np.zeros((self.n_agents, self.obs_dim), dtype=np.float32)
        self.write_observations(observations, rows)
        return rows

    def agent_actions(self, rows: np.ndarray, agents: Sequence[str] | None = None) -> dict[str, np.ndarray]:
        """One env copy's ``(n_agents, act_dim)`` padded action rows as ``{agent: action}``, padding cut off.

        :param agents: the agents to include (those still in the episode); default every agent
        """
        if agents is None:  # every agent: its row, cut (the per-step case, by C-level map over precomputed cuts)
            return dict(zip(self.agent_names, map(getitem, rows, self._action_cuts)))
        index = self._agent_index
        return {name: rows[index[name], : self._act_dim_of[name]] for name in agents}

    @functools.cached_property
    def _action_cuts(self) -> list[slice]:
        return [slice(0, dim) for dim in self.act_dims]

    @functools.cached_property
    def _observation_cuts(self) -> list[slice]:
        return [slice(0, dim) for dim in self.obs_dims]

    @functools.cached_property
    def _agent_index(self) -> dict[str, int]:
        return {name: k for k, name in enumerate(self.agent_names)}

    @functools.cached_property
    def _act_dim_of(self) -> dict[str, int]:
        return dict(zip(self.agent_names, self.act_dims))
