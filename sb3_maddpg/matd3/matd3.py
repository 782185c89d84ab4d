"""MATD3: MADDPG with TD3's remedies for overestimation (Ackermann et al., 2019)."""

from __future__ import annotations

from typing import Any, TypeVar

import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_maddpg.common.persistence import register_safe_class
from sb3_maddpg.maddpg.maddpg import MADDPG
from sb3_maddpg.maddpg.policies import MADDPGPolicy

# Files saved before MATD3 shared MADDPG's policy (n_critics=2 in policy_kwargs, as SB3's DDPG sets its
# n_critics) name the policy class that MATD3 had then.
register_safe_class(MADDPGPolicy, name="sb3_maddpg.matd3.policies:MATD3Policy")

SelfMATD3 = TypeVar("SelfMATD3", bound="MATD3")


class MATD3(MADDPG):
    """Multi-Agent TD3: MADDPG with twin centralised critics, target policy smoothing and delayed actor updates.

    Paper: Ackermann et al., 2019, "Reducing Overestimation Bias in Multi-Agent Domains Using Double
    Centralized Critics", https://arxiv.org/abs/1910.01465. It is :class:`~sb3_maddpg.maddpg.maddpg.MADDPG`
    with other defaults, as SB3's TD3 is DDPG with other defaults (and the policy, MADDPG's, the same):

    - two critics per agent (``policy_kwargs`` defaults to ``n_critics=2``): each agent's target
      ``y_i = r_i + gamma * (1 - d_i) * min_k Q'_i^k(x', a'_1, ..., a'_N)``;
    - target policy smoothing: ``a'_j = clip(mu'_j(o'_j) + clip(eps, -c, c), -1, 1)``,
      ``eps ~ N(0, 0.2)``, ``c = 0.5`` (``tanh`` actions; discrete and simplex target actions are
      Gumbel-softmax samples already);
    - the actors and all target networks are updated once every ``policy_delay = 2`` critic updates.

    Every parameter is MADDPG's (see there); these defaults differ:

    :param policy_kwargs: keyword arguments of the policy (see :class:`~sb3_maddpg.maddpg.policies.MADDPGPolicy`);
        ``n_critics`` defaults to 2 (MADDPG: 1)
    :param target_policy_noise: the std of the target smoothing noise (MADDPG: 0)
    :param target_noise_clip: the bound of its absolute value
    :param policy_delay: critic updates per actor and target update (MADDPG: 1)
    """

    def __init__(
        self,
        policy: str | type[MADDPGPolicy],
        env: GymEnv | str,
        learning_rate: float | str | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 1000,
        batch_size: int = 256,
        tau: float = 0.01,
        gamma: float = 0.95,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        exploration_noise: float = 0.1,
        noise_type: str = "normal",
        action_noise: ActionNoise | None = None,
        gumbel_estimator: str = "soft",
        gumbel_temperature: float | str | Schedule = 1.0,
        max_grad_norm: float | None = 0.5,
        actor_reg: float = 1e-3,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        optimize_memory_usage: bool = False,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        gumbel_estimator_kwargs: dict[str, Any] | None = None,
        n_sub_policies: int = 1,
        sub_policy_per_team: bool = False,
        infer_policies: bool = False,
        inference_entropy_weight: float = 1e-3,
        target_policy_noise: float = 0.2,
        target_noise_clip: float = 0.5,
        policy_delay: int = 2,
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy=policy,
            env=env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            exploration_noise=exploration_noise,
            noise_type=noise_type,
            action_noise=action_noise,
            gumbel_estimator=gumbel_estimator,
            gumbel_temperature=gumbel_temperature,
            max_grad_norm=max_grad_norm,
            actor_reg=actor_reg,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            gumbel_estimator_kwargs=gumbel_estimator_kwargs,
            n_sub_policies=n_sub_policies,
            sub_policy_per_team=sub_policy_per_team,
            infer_policies=infer_policies,
            inference_entropy_weight=inference_entropy_weight,
            target_policy_noise=target_policy_noise,
            target_noise_clip=target_noise_clip,
            policy_delay=policy_delay,
            _init_setup_model=_init_setup_model,
        )

    def _setup_model(self) -> None:
        # MATD3's default, as SB3's DDPG sets its n_critics=1; here rather than in __init__ so that a loaded
        # file whose policy_kwargs lack it (saved with the former MATD3Policy, whose default it was) gets it too.
        self.policy_kwargs = {"n_critics": 2, **self.policy_kwargs}
        super()._setup_model()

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
