"""Row ↔ (env copy, agent) arithmetic of a :class:`~sb3_ma3po.MultiAgentVecEnv` — in one place.

A multi-agent VecEnv has ``num_envs == n_envs * n_agents`` rows; row ``i`` is env copy ``i // n_agents``,
agent ``i % n_agents`` (SuperSuit's layout): the rows are *copy-major*. Everything that converts between
the two views calls these; they work on NumPy arrays and torch tensors alike.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np
import torch as th

Array = TypeVar("Array", np.ndarray, th.Tensor)


def copy_of_row(row: int, n_agents: int) -> int:
    """The env copy that row ``row`` belongs to."""
    return row // n_agents


def first_row_of_copy(copy: int, n_agents: int) -> int:
    """The row of agent 0 of env copy ``copy``."""
    return copy * n_agents


def rows_to_copies(rows: Array, n_agents: int) -> Array:
    """``(n_envs * n_agents, ...)`` rows → ``(n_envs, n_agents, ...)``: one entry per copy, agents along axis 1.

    :raises ValueError: if the rows are not a whole number of copies
    """
    if rows.shape[0] % n_agents:
        raise ValueError(
            f"Expected the rows of all {n_agents} agents of each env copy, in the VecEnv's order (row i = copy "
            f"i // {n_agents}, agent i % {n_agents}), or a dict {{agent: observation}}; got {rows.shape[0]} rows."
        )
    return rows.reshape(rows.shape[0] // n_agents, n_agents, *rows.shape[1:])


def copies_to_rows(per_copy: Array) -> Array:
    """``(n_envs, n_agents, ...)`` → ``(n_envs * n_agents, ...)`` rows (the inverse of :func:`rows_to_copies`)."""
    return per_copy.reshape(per_copy.shape[0] * per_copy.shape[1], *per_copy.shape[2:])


def first_rows(rows: Array, n_agents: int) -> Array:
    """The entry of each copy's first row (agent 0): per-copy values the VecEnv repeats on every row."""
    return rows[::n_agents]
