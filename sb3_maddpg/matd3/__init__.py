from sb3_maddpg.matd3.matd3 import MATD3
from sb3_maddpg.matd3.policies import MATD3Policy

MlpPolicy = MATD3Policy

__all__ = ["MATD3", "MATD3Policy", "MlpPolicy"]
