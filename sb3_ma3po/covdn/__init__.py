from sb3_ma3po.covdn.covdn import COMIX, COVDN

__all__ = ["COMIX", "COVDN"]
