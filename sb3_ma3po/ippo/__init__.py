from sb3_ma3po.ippo.ippo import IPPO

__all__ = ["IPPO"]
