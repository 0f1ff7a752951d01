"""Policy aliases of MA3PO (and MAPPO)."""

from sb3_ma3po.common.policies import MA3POPolicy

MlpPolicy = MA3POPolicy
