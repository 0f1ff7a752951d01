from sb3_ma3po.mappo.mappo import MAPPO
from sb3_ma3po.mappo.policies import MlpPolicy

__all__ = ["MAPPO", "MlpPolicy"]
