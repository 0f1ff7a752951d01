"""Padding of unequal agent spaces to one common ``Box`` — the only place that knows about padded dimensions.

Heterogeneous teams (MaMuJoCo Humanoid ``9|8``, Hopper ``3x1``) have agents whose observation and action
sizes differ. SB3 needs one observation and one action space for all rows of a ``VecEnv``, so both are
padded to the largest agent:

- observations get trailing zeros;
- actions get trailing dimensions that are **cut off before the environment sees them**, and that the
  policies mask out of log-probabilities and entropy (``action_mask``);
- an action position whose bounds differ between the agents that have it is ``[-1, 1]`` in the common space,
  and each agent's value there is mapped affinely onto the agent's own bounds before the env sees it
  (``action_rescale``), so that every agent acts within its own ``action_space(agent)``.

SuperSuit's ``pad_observations_v0`` / ``pad_action_space_v0`` do the same through a parallel→AEC→parallel
round trip that costs 2.8x throughput on Hopper 3x1 (``docs/algorithm.md``, §SuperSuit and SB3); this module
pads in place.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from operator import getitem
from typing import cast

import numpy as np
from gymnasium import spaces


def check_box_spaces(agent_names: Sequence[str], agent_spaces: Sequence[spaces.Space], kind: str) -> None:
    """Raise a ``ValueError`` naming the first agent whose ``kind`` space is not a 1-D ``Box``."""
    for name, space in zip(agent_names, agent_spaces):
        if not isinstance(space, spaces.Box) or len(space.shape) != 1:
            if kind == "action":
                need = "sb3_ma3po supports continuous control only, every agent's action space must be a 1-D Box"
            else:
                need = "every agent's observation space must be a 1-D Box (flatten it first, e.g. supersuit.flatten_v0(env))"
            raise ValueError(f"Agent {name!r} has {kind} space {space}: {need}.")


def _disagreeing_positions(action_spaces: Sequence[spaces.Box], act_dims: Sequence[int]) -> np.ndarray:
    """``(act_dim,)`` bool: the action positions whose bounds are not the same for every agent that has them."""
    mapped = np.zeros(max(act_dims), dtype=bool)
    for j in range(len(mapped)):
        bounds = {(float(s.low[j]), float(s.high[j])) for s, dim in zip(action_spaces, act_dims) if j < dim}
        mapped[j] = len(bounds) > 1
    return mapped


def _action_rescale(
    agent_names: Sequence[str],
    action_spaces: Sequence[spaces.Box],
    act_dims: Sequence[int],
    mapped: np.ndarray,
    common_low: np.ndarray,
    common_high: np.ndarray,
) -> tuple[tuple[tuple[float, ...], ...], ...] | None:
    """:attr:`AgentPadding.action_rescale` of the ``mapped`` positions (``None`` if there are none); raises a
    ``ValueError`` naming the agent whose bound at a mapped position is infinite (it cannot be mapped onto)."""
    if not mapped.any():
        return None
    n_agents, act_dim = len(action_spaces), len(mapped)
    scale, offset = np.ones((n_agents, act_dim)), np.zeros((n_agents, act_dim))
    low, high = np.tile(common_low, (n_agents, 1)), np.tile(common_high, (n_agents, 1))
    for k, (name, space, dim) in enumerate(zip(agent_names, action_spaces, act_dims)):
        own = mapped[:dim]
        if not (np.isfinite(space.low[own]).all() and np.isfinite(space.high[own]).all()):
            raise ValueError(
                f"Agent {name!r} has action space {space}: where agents' action bounds differ (positions "
                f"{np.flatnonzero(mapped).tolist()}), sb3_ma3po maps [-1, 1] onto each agent's own bounds and needs them "
                "finite: wrap the env so that this agent's action space is bounded there."
            )
        low[k, :dim], high[k, :dim] = space.low, space.high
        scale[k, :dim][own] = (space.high[own].astype(np.float64) - space.low[own]) / 2
        offset[k, :dim][own] = (space.high[own].astype(np.float64) + space.low[own]) / 2
    return tuple(tuple(map(tuple, array.tolist())) for array in (scale, offset, low, high))


@dataclass(frozen=True)
class AgentPadding:
    """How each agent's observation and action map into the common padded spaces.

    :param agent_names: the agents, in the env's ``possible_agents`` order
    :param obs_dims: each agent's own observation size
    :param act_dims: each agent's own action size
    :param observation_space: the common padded observation space (float32)
    :param action_space: the common padded action space (float32): each position has the bounds of the
        agents that have it where they agree, ``[-1, 1]`` where they differ (see ``action_rescale``) or where
        no agent has it
    :param action_rescale: ``None`` if the agents agree on the bounds of every action position they share;
        otherwise ``(scale, offset, low, high)``, each ``(n_agents, act_dim)`` nested tuples: an agent's env
        action is ``clip(scale * u + offset, low, high)`` of its common-space action ``u`` (scale 1 and offset
        0 where nothing is mapped; ``low`` / ``high`` the agent's own bounds, and the common ones at its padded
        positions)
    """

    agent_names: tuple[str, ...]
    obs_dims: tuple[int, ...]
    act_dims: tuple[int, ...]
    observation_space: spaces.Box
    action_space: spaces.Box
    action_rescale: tuple[tuple[tuple[float, ...], ...], ...] | None = None

    @classmethod
    def from_spaces(
        cls,
        agent_names: Sequence[str],
        observation_spaces: Sequence[spaces.Space],
        action_spaces: Sequence[spaces.Space],
    ) -> AgentPadding:
        check_box_spaces(agent_names, action_spaces, "action")
        check_box_spaces(agent_names, observation_spaces, "observation")
        # 1-D Boxes, checked just above
        observation_boxes = cast("Sequence[spaces.Box]", observation_spaces)
        action_boxes = cast("Sequence[spaces.Box]", action_spaces)
        obs_dims = tuple(int(s.shape[0]) for s in observation_boxes)
        act_dims = tuple(int(s.shape[0]) for s in action_boxes)
        obs_low = np.full(max(obs_dims), np.inf, dtype=np.float64)
        obs_high = np.full(max(obs_dims), -np.inf, dtype=np.float64)
        act_low = np.full(max(act_dims), np.inf, dtype=np.float64)
        act_high = np.full(max(act_dims), -np.inf, dtype=np.float64)
        for space, dim in zip(observation_boxes, obs_dims):
            obs_low[:dim] = np.minimum(obs_low[:dim], space.low)
            obs_high[:dim] = np.maximum(obs_high[:dim], space.high)
        for space, dim in zip(action_boxes, act_dims):
            act_low[:dim] = np.minimum(act_low[:dim], space.low)
            act_high[:dim] = np.maximum(act_high[:dim], space.high)
        if min(obs_dims) < max(obs_dims):  # padded observation entries are zeros
            obs_low = np.minimum(obs_low, 0.0)
            obs_high = np.maximum(obs_high, 0.0)
        act_low[~np.isfinite(act_low)] = -1.0  # dims no agent has cannot occur; keep the space finite
        act_high[~np.isfinite(act_high)] = 1.0
        mapped = _disagreeing_positions(action_boxes, act_dims)
        rescale = _action_rescale(agent_names, action_boxes, act_dims, mapped, act_low, act_high)
        act_low[mapped], act_high[mapped] = -1.0, 1.0
        return cls(
            agent_names=tuple(agent_names),
            obs_dims=obs_dims,
            act_dims=act_dims,
            observation_space=spaces.Box(obs_low.astype(np.float32), obs_high.astype(np.float32), dtype=np.float32),
            action_space=spaces.Box(act_low.astype(np.float32), act_high.astype(np.float32), dtype=np.float32),
            action_rescale=rescale,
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

    def env_actions(self, rows: np.ndarray) -> np.ndarray:
        """Common-space action rows ``(..., n_agents, act_dim)`` in every agent's own bounds: ``rows`` itself
        unless the agents' bounds differ at some position (:attr:`action_rescale`)."""
        if self.action_rescale is None:
            return rows
        scale, offset, low, high = self._rescale_arrays
        return np.clip(rows * scale + offset, low, high).astype(np.float32, copy=False)

    @functools.cached_property
    def _rescale_arrays(self) -> tuple[np.ndarray, ...]:
        assert self.action_rescale is not None
        return tuple(np.asarray(array, dtype=np.float32) for array in self.action_rescale)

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
        unknown = set(observations) - set(self.agent_names)
        if unknown:  # a misspelt or another env's agent was ignored silently
            raise ValueError(
                f"Observations of agents the team does not have: {sorted(unknown)}; its agents: {list(self.agent_names)}."
            )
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
