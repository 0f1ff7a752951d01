"""Row ↔ (env copy, agent) arithmetic of a :class:`~sb3_ma3po.MultiAgentVecEnv` — in one place.

A multi-agent VecEnv has ``num_envs == n_envs * n_agents`` rows; row ``i`` is env copy ``i // n_agents``,
agent ``i % n_agents`` (SuperSuit's layout). Everything that converts between the two views calls these.
"""

from __future__ import annotations

import numpy as np


def copy_of_row(row: int, n_agents: int) -> int:
    """The env copy that row ``row`` belongs to."""
    return row // n_agents


def agent_of_row(row: int, n_agents: int) -> int:
    """The agent (index into ``agent_names``) that row ``row`` belongs to."""
    return row % n_agents


def first_row_of_copy(copy: int, n_agents: int) -> int:
    """The row of agent 0 of env copy ``copy``."""
    return copy * n_agents


def rows_to_copies(x: np.ndarray, n_agents: int) -> np.ndarray:
    """``(n_envs * n_agents, ...)`` → ``(n_envs, n_agents, ...)`` (a view)."""
    return x.reshape(-1, n_agents, *x.shape[1:])


def copies_to_rows(x: np.ndarray) -> np.ndarray:
    """``(n_envs, n_agents, ...)`` → ``(n_envs * n_agents, ...)`` (a view)."""
    return x.reshape(-1, *x.shape[2:])


def agent_ids_of_rows(n_envs: int, n_agents: int) -> np.ndarray:
    """The agent index of every row, ``(n_envs * n_agents,)``."""
    return np.tile(np.arange(n_agents), n_envs)
