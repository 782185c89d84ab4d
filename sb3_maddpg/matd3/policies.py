"""MATD3's policy: MADDPG's, with two centralised critics per agent."""

from __future__ import annotations

from typing import Any

from sb3_maddpg.maddpg.policies import MADDPGPolicy


class MATD3Policy(MADDPGPolicy):
    """Decentralised actors ``mu_i(o_i)`` and twin centralised critics ``Q_i^1, Q_i^2(x, a_1..a_N)``.

    MADDPG's policy with ``n_critics=2`` by default: each agent's critic target is the smaller of
    its two target critics, and its actor follows the first critic. See
    :class:`~sb3_maddpg.maddpg.policies.MADDPGPolicy` for the parameters.
    """

    def __init__(self, *args: Any, n_critics: int = 2, **kwargs: Any) -> None:
        super().__init__(*args, n_critics=n_critics, **kwargs)
