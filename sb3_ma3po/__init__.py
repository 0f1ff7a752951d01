"""sb3-ma3po: cooperative multi-agent continuous control for Stable-Baselines3."""

import os

from sb3_ma3po.common.callbacks import EvalCallback
from sb3_ma3po.common.evaluation import evaluate_policy
from sb3_ma3po.common.monitor import MultiAgentMonitor
from sb3_ma3po.common.vec_env import MultiAgentVecEnv, find_ma_vec_env, make_ma_vec_env
from sb3_ma3po.covdn import COMIX, COVDN
from sb3_ma3po.envs import THESIS_ENV_IDS, register_env, registered_env_ids
from sb3_ma3po.ippo import IPPO
from sb3_ma3po.ma3po import MA3PO
from sb3_ma3po.maddpg import MADDPG, FacMADDPG
from sb3_ma3po.mappo import MAPPO

with open(os.path.join(os.path.dirname(__file__), "version.txt")) as file_handler:
    __version__ = file_handler.read().strip()

__all__ = [
    "COMIX",
    "COVDN",
    "IPPO",
    "MA3PO",
    "MADDPG",
    "MAPPO",
    "THESIS_ENV_IDS",
    "EvalCallback",
    "FacMADDPG",
    "MultiAgentMonitor",
    "MultiAgentVecEnv",
    "__version__",
    "evaluate_policy",
    "find_ma_vec_env",
    "make_ma_vec_env",
    "register_env",
    "registered_env_ids",
]
