"""Baselines beside the package's algorithms: SB3's PPO with one policy shared by all agents
(:mod:`~sb3_maddpg.baselines.ppo`)."""

from sb3_maddpg.baselines.ppo import SharedPolicyAdapter, SuperSuitVecEnv, make_supersuit_vec_env

__all__ = ["SharedPolicyAdapter", "SuperSuitVecEnv", "make_supersuit_vec_env"]
