from sb3_ma3po.maddpg.maddpg import MADDPG, FacMADDPG

__all__ = ["MADDPG", "FacMADDPG"]
