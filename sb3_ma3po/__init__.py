"""sb3-ma3po: cooperative multi-agent continuous control for Stable-Baselines3."""

import os

from sb3_ma3po.common.vec_env import MultiAgentVecEnv, find_ma_vec_env, make_ma_vec_env
from sb3_ma3po.envs import THESIS_ENV_IDS, register_env, registered_env_ids

with open(os.path.join(os.path.dirname(__file__), "version.txt")) as file_handler:
    __version__ = file_handler.read().strip()

__all__ = [
    "THESIS_ENV_IDS",
    "MultiAgentVecEnv",
    "__version__",
    "find_ma_vec_env",
    "make_ma_vec_env",
    "register_env",
    "registered_env_ids",
]
