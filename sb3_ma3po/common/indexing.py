"""Row ↔ (env copy, agent) arithmetic of a :class:`~sb3_ma3po.MultiAgentVecEnv` — in one place.

A multi-agent VecEnv has ``num_envs == n_envs * n_agents`` rows; row ``i`` is env copy ``i // n_agents``,
agent ``i % n_agents`` (SuperSuit's layout). Everything that converts between the two views calls these.
"""

from __future__ import annotations


def copy_of_row(row: int, n_agents: int) -> int:
    """The env copy that row ``row`` belongs to."""
    return row // n_agents


def first_row_of_copy(copy: int, n_agents: int) -> int:
    """The row of agent 0 of env copy ``copy``."""
    return copy * n_agents
