from sb3_ma3po.ma3po.policies import MlpPolicy
from sb3_ma3po.mappo.mappo import MAPPO

__all__ = ["MAPPO", "MlpPolicy"]
