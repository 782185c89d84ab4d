from sb3_maddpg.maddpg.policies import MADDPGPolicy
from sb3_maddpg.matd3.matd3 import MATD3

MlpPolicy = MADDPGPolicy

__all__ = ["MATD3", "MlpPolicy"]
