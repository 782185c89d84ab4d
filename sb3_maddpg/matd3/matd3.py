"""MATD3: MADDPG with TD3's remedies for overestimation (Ackermann et al., 2019)."""

from __future__ import annotations

from typing import Any, ClassVar, TypeVar

from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_maddpg.maddpg.maddpg import MADDPG
from sb3_maddpg.matd3.policies import MATD3Policy

SelfMATD3 = TypeVar("SelfMATD3", bound="MATD3")


class MATD3(MADDPG):
    """Multi-Agent TD3: MADDPG with twin centralised critics, target policy smoothing and delayed actor updates.

    Paper: Ackermann et al., 2019, "Reducing Overestimation Bias in Multi-Agent Domains Using Double
    Centralized Critics", https://arxiv.org/abs/1910.01465. It is :class:`~sb3_maddpg.maddpg.maddpg.MADDPG`
    with other defaults, as SB3's DDPG is TD3 with other defaults:

    - two critics per agent (``MATD3Policy``, ``n_critics=2``): each agent's target
      ``y_i = r_i + gamma * (1 - d_i) * min_k Q'_i^k(x', a'_1, ..., a'_N)``;
    - target policy smoothing: ``a'_j = clip(mu'_j(o'_j) + clip(eps, -c, c), -1, 1)``,
      ``eps ~ N(0, 0.2)``, ``c = 0.5`` (``tanh`` actions; discrete and simplex target actions are
      Gumbel-softmax samples already);
    - the actors and all target networks are updated once every ``policy_delay = 2`` critic updates.

    Every parameter is MADDPG's (see there); these defaults differ:

    :param target_policy_noise: the std of the target smoothing noise (MADDPG: 0)
    :param target_noise_clip: the bound of its absolute value
    :param policy_delay: critic updates per actor and target update (MADDPG: 1)
    :param kwargs: MADDPG's other parameters, with MADDPG's defaults
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MATD3Policy}
    policy: MATD3Policy

    def __init__(
        self,
        policy: str | type[MATD3Policy],
        env: Any,
        *args: Any,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        policy_delay: int = 2,
        **kwargs: Any,
    ) -> None:
        super().__init__(
            policy,
            env,
            *args,
            target_policy_noise=target_policy_noise,
            target_noise_clip=target_noise_clip,
            policy_delay=policy_delay,
            **kwargs,
        )

    def learn(
        self: SelfMATD3,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "MATD3",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMATD3:
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
