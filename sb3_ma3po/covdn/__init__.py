from sb3_ma3po.covdn.covdn import COMIX, COVDN
from sb3_ma3po.covdn.policies import MlpPolicy

__all__ = ["COMIX", "COVDN", "MlpPolicy"]
