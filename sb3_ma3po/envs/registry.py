"""Env ids understood by :func:`sb3_ma3po.make_ma_vec_env`.

- ``MaMuJoCo-<scenario>-<agent_conf>``: any Gymnasium-Robotics ``mamujoco_v1`` scenario and partition
  (``|`` written ``_``), see :mod:`sb3_ma3po.envs.mamujoco`;
- ``PredatorPrey-3a``: FACMAC's continuous predator-prey, see :mod:`sb3_ma3po.envs.predator_prey`;
- anything added with :func:`register_env`.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

from gymnasium.envs.registration import parse_env_id
from pettingzoo.utils.env import ParallelEnv

from sb3_ma3po.envs.mamujoco import MAMUJOCO_PATTERN, MAMUJOCO_PREFIX, THESIS_MAMUJOCO_IDS, make_mamujoco
from sb3_ma3po.envs.predator_prey import PredatorPreyEnv

THESIS_ENV_IDS = ("PredatorPrey-3a", *THESIS_MAMUJOCO_IDS)

_REGISTRY: dict[str, Callable[..., ParallelEnv]] = {
    "PredatorPrey-3a": functools.partial(PredatorPreyEnv, n_predators=3),
}


def register_env(env_id: str, factory: Callable[..., ParallelEnv], overwrite: bool = False) -> None:
    """Register ``factory`` (keyword arguments → PettingZoo ``ParallelEnv``) under ``env_id``.

    ``env_id`` must be a valid gymnasium id (so rl_zoo3 can use it) and must not start with ``MaMuJoCo-``.
    """
    try:
        parse_env_id(env_id)
    except Exception as error:
        raise ValueError(f"env_id {env_id!r} is not a valid gymnasium id: {error}") from error
    if env_id.startswith(MAMUJOCO_PREFIX):
        raise ValueError(f"Ids starting with {MAMUJOCO_PREFIX!r} are reserved for {MAMUJOCO_PATTERN}.")
    if env_id in _REGISTRY and not overwrite:
        raise ValueError(f"{env_id!r} is already registered; pass overwrite=True to replace it.")
    if not callable(factory):
        raise TypeError(f"factory must be callable, got {factory!r}.")
    _REGISTRY[env_id] = factory


def registered_env_ids() -> list[str]:
    """The explicitly registered ids and the thesis' MaMuJoCo ids (any other partition works too)."""
    return sorted({*_REGISTRY, *THESIS_MAMUJOCO_IDS})


def is_registered(env_id: str) -> bool:
    return env_id in _REGISTRY or env_id.startswith(MAMUJOCO_PREFIX)


def check_env_id(env_id: str) -> None:
    """Fail early, with the list of known ids, for an id the registry cannot build; a MaMuJoCo id is built once (and
    closed), so that a scenario or partition Gymnasium-Robotics does not have fails here, naming those it has."""
    if not is_registered(env_id):
        make_parallel_env(env_id)  # raises the error listing the known ids and the MaMuJoCo pattern
    elif env_id.startswith(MAMUJOCO_PREFIX):
        make_parallel_env(env_id).close()


def make_parallel_env(env_id: str, **kwargs: Any) -> ParallelEnv:
    """Build the PettingZoo parallel env registered as ``env_id``."""
    if env_id.startswith(MAMUJOCO_PREFIX):
        return make_mamujoco(env_id, **kwargs)
    if env_id not in _REGISTRY:
        raise ValueError(
            f"Unknown env id {env_id!r}. Known ids: {', '.join(registered_env_ids())}; "
            f"or {MAMUJOCO_PATTERN} for any Gymnasium-Robotics MaMuJoCo partition (write '|' as '_'); "
            "or pass a callable returning a PettingZoo ParallelEnv."
        )
    return _REGISTRY[env_id](**kwargs)
