"""Multi-agent environments of sb3-maddpg: PettingZoo parallel envs and their joint Gymnasium form.

This package depends on numpy, gymnasium, pettingzoo and opencv only (never on torch or
SB3), so PettingZoo users can use the environments without the algorithms.
"""

from sb3_maddpg.envs.joint_env import AgentSpec, JointEnv, make_joint_env
from sb3_maddpg.envs.registration import env_ids, register_envs

register_envs()

__all__ = ["AgentSpec", "JointEnv", "env_ids", "make_joint_env", "register_envs"]
