from sb3_maddpg.maddpg.maddpg import MADDPG
from sb3_maddpg.maddpg.policies import MADDPGPolicy

MlpPolicy = MADDPGPolicy

__all__ = ["MADDPG", "MADDPGPolicy", "MlpPolicy"]
