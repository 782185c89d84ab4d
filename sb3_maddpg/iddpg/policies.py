"""IDDPG's policy: MADDPG's, with each critic local to its agent."""

from sb3_maddpg.common.policies import LocalCritic
from sb3_maddpg.maddpg.policies import MADDPGPolicy


class IDDPGPolicy(MADDPGPolicy):
    """Decentralised actors ``mu_i(o_i)`` and local critics ``Q_i(o_i, a_i)``.

    Everything else (batching over agents, discrete actions, encoders) is MADDPG's policy;
    see :class:`~sb3_maddpg.maddpg.policies.MADDPGPolicy` for the parameters.
    """

    critic_class = LocalCritic
