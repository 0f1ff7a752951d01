from sb3_ma3po.maddpg.maddpg import MADDPG, FacMADDPG
from sb3_ma3po.maddpg.policies import MlpPolicy

__all__ = ["MADDPG", "FacMADDPG", "MlpPolicy"]
