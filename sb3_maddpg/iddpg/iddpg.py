"""IDDPG: independent DDPG learners, the baseline of the MADDPG paper."""

from __future__ import annotations

from typing import ClassVar, TypeVar

from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_maddpg.iddpg.policies import IDDPGPolicy
from sb3_maddpg.maddpg.maddpg import MADDPG

SelfIDDPG = TypeVar("SelfIDDPG", bound="IDDPG")


class IDDPG(MADDPG):
    """Independent DDPG: each agent learns a DDPG critic over its own observation and action.

    The training loop, replay buffer, exploration and every hyperparameter are MADDPG's (see
    :class:`~sb3_maddpg.maddpg.maddpg.MADDPG`); only the critic's input differs, which makes
    IDDPG the paper's decentralised baseline: the same budget, the same networks, no
    information about the other agents in the critic.
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": IDDPGPolicy}
    policy: IDDPGPolicy

    def learn(
        self: SelfIDDPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "IDDPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfIDDPG:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
