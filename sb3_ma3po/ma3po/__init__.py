from sb3_ma3po.ma3po.ma3po import MA3PO
from sb3_ma3po.ma3po.policies import MlpPolicy

__all__ = ["MA3PO", "MlpPolicy"]
