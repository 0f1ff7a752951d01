"""Environments: MaMuJoCo ids, continuous predator-prey, and the id registry."""

from sb3_ma3po.envs.mamujoco import THESIS_MAMUJOCO_IDS, parse_mamujoco_id
from sb3_ma3po.envs.predator_prey import PredatorPreyEnv
from sb3_ma3po.envs.registry import THESIS_ENV_IDS, make_parallel_env, register_env, registered_env_ids

__all__ = [
    "THESIS_ENV_IDS",
    "THESIS_MAMUJOCO_IDS",
    "PredatorPreyEnv",
    "make_parallel_env",
    "parse_mamujoco_id",
    "register_env",
    "registered_env_ids",
]
