"""IDDPG's policy: MADDPG's, with each critic local to its agent."""

from __future__ import annotations

from sb3_maddpg.common.policies import LocalCritic
from sb3_maddpg.maddpg.policies import MADDPGPolicy


class IDDPGPolicy(MADDPGPolicy):
    """Decentralised actors ``mu_i(o_i)`` and local critics ``Q_i(o_i, a_i)``.

    Everything else (batching over agents, discrete actions, encoders) is MADDPG's policy;
    see :class:`~sb3_maddpg.maddpg.policies.MADDPGPolicy` for the parameters.
    """

    centralised_critic = False

    def make_critic(self, net_arch: list[int]) -> LocalCritic:
        """Every agent's local critics (:class:`~sb3_maddpg.common.policies.LocalCritic`)."""
        return LocalCritic(
            self.n_agents,
            self.feature_dim,
            self.act_dim,
            net_arch,
            n_critics=self.n_critics,
            activation_fn=self.activation_fn,
            share_parameters=self.share_parameters,
            branch_size=self.critic_branch_size,
        )
