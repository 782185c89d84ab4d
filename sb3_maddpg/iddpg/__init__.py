from sb3_maddpg.iddpg.iddpg import IDDPG
from sb3_maddpg.iddpg.policies import IDDPGPolicy

MlpPolicy = IDDPGPolicy

__all__ = ["IDDPG", "IDDPGPolicy", "MlpPolicy"]
