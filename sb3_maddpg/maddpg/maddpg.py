"""MADDPG: Multi-Agent Deep Deterministic Policy Gradient (Lowe et al., 2017)."""

from __future__ import annotations

import pathlib
from collections import deque
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import polyak_update, safe_mean

from sb3_maddpg.common.batched import clip_grad_norm_per_member
from sb3_maddpg.common.buffers import MultiAgentReplayBuffer
from sb3_maddpg.common.gumbel import ESTIMATORS
from sb3_maddpg.common.persistence import check_agent_spec, read_saved_data, write_atomically
from sb3_maddpg.common.schedules import make_schedule
from sb3_maddpg.envs.joint_env import AgentSpec
from sb3_maddpg.maddpg.policies import MADDPGPolicy

SelfMADDPG = TypeVar("SelfMADDPG", bound="MADDPG")
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")


class MADDPG(OffPolicyAlgorithm):
    """Multi-Agent DDPG: decentralised actors, centralised critics (Lowe et al., 2017).

    Paper: https://arxiv.org/abs/1706.02275. Each agent ``i`` has an actor ``mu_i(o_i)`` and a
    critic ``Q_i(x, a_1, ..., a_N)`` trained on its own reward, so cooperative, competitive and
    mixed tasks all work. The env is a joint env (see :class:`~sb3_maddpg.envs.JointEnv`):
    observations ``(N, obs_dim)``, actions ``(N, act_dim)`` or ``MultiDiscrete``.

    :param policy: the policy model (``"MlpPolicy"``)
    :param env: the joint env (or its registered id)
    :param learning_rate: learning rate of actors and critics (a float or a schedule)
    :param buffer_size: replay buffer size (transitions)
    :param learning_starts: env steps of uniform random actions before learning starts
    :param batch_size: minibatch size of each update
    :param tau: the soft (Polyak) update coefficient of the target networks
    :param gamma: the discount factor
    :param train_freq: update every ``train_freq`` steps, or a tuple ``(n, "step"|"episode")``
    :param gradient_steps: gradient steps per update (``-1``: as many as env steps collected)
    :param exploration_noise: the std (scalar, in the [-1, 1] action scale) of the exploration
        noise for continuous actions; ignored for discrete actions, which explore by sampling
    :param noise_type: ``"normal"`` or ``"ornstein-uhlenbeck"``
    :param action_noise: an explicit SB3 action noise, shaped like the joint action
        (overrides ``exploration_noise``)
    :param gumbel_estimator: discrete actions: ``"soft"`` (the paper) or ``"straight_through"``
    :param gumbel_temperature: the Gumbel-softmax temperature: a float, a schedule of the
        remaining progress, or a string such as ``"lin_1.0_0.5"`` (see
        :func:`~sb3_maddpg.common.schedules.make_schedule`); updated every env step
    :param max_grad_norm: each agent's gradient-norm clip (``None``: no clipping)
    :param actor_reg: weight of the L2 penalty on the actors' pre-activation outputs
    :param replay_buffer_class: replay buffer class (default :class:`MultiAgentReplayBuffer`)
    :param replay_buffer_kwargs: keyword arguments of the replay buffer
    :param optimize_memory_usage: SB3's memory-efficient replay buffer variant
    :param policy_kwargs: keyword arguments of the policy (see :class:`MADDPGPolicy`)
    :param stats_window_size: episodes averaged in the rollout logs
    :param tensorboard_log: TensorBoard log folder (``None``: no TensorBoard)
    :param verbose: 0 silent, 1 info, 2 debug
    :param seed: the random seed
    :param device: the torch device (``"auto"``: CUDA when available)
    :param _init_setup_model: build the networks now (``load`` passes ``False``)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MADDPGPolicy}
    policy: MADDPGPolicy

    def __init__(
        self,
        policy: str | type[MADDPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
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
        _init_setup_model: bool = True,
    ) -> None:
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            tau,
            gamma,
            train_freq,
            gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            optimize_memory_usage=optimize_memory_usage,
            policy_kwargs=policy_kwargs,
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            device=device,
            seed=seed,
            sde_support=False,
            supported_action_spaces=(spaces.Box, spaces.MultiDiscrete),
            support_multi_env=True,
        )
        if gumbel_estimator not in ESTIMATORS:
            raise ValueError(f"gumbel_estimator must be one of {ESTIMATORS}, got {gumbel_estimator!r}.")
        if noise_type not in NOISE_TYPES:
            raise ValueError(f"noise_type must be one of {NOISE_TYPES}, got {noise_type!r}.")
        self.exploration_noise, self.noise_type = exploration_noise, noise_type
        self.gumbel_estimator, self.gumbel_temperature = gumbel_estimator, gumbel_temperature
        self.max_grad_norm, self.actor_reg = max_grad_norm, actor_reg
        self.agent_spec: AgentSpec | None = None
        if _init_setup_model:
            self._setup_model()

    # -- set-up -------------------------------------------------------------------------------
    @staticmethod
    def _agent_spec_of(env: Any) -> AgentSpec | None:
        """The spec a (vectorised) joint env declares, or ``None`` for an env without one."""
        try:
            return env.get_attr("agent_spec", indices=[0])[0]
        except AttributeError:
            return None

    def _setup_model(self) -> None:
        env_spec = self._agent_spec_of(self.env) if self.env is not None else None
        check_agent_spec(self.agent_spec, env_spec)
        self.agent_spec = (
            self.agent_spec or env_spec or AgentSpec.from_spaces(self.observation_space, self.action_space)
        )
        self.policy_kwargs = {**self.policy_kwargs, "agent_spec": self.agent_spec}
        if self.replay_buffer_class is None:
            self.replay_buffer_class = MultiAgentReplayBuffer
        critic_input = self.policy_kwargs.get("critic_input", "auto")
        if issubclass(self.replay_buffer_class, MultiAgentReplayBuffer) and self.policy_class.critic_uses_state(
            self.agent_spec, critic_input
        ):
            self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "state_dim": self.agent_spec.state_dim}
        super()._setup_model()
        self._create_aliases()
        self.temperature_schedule = make_schedule(self.gumbel_temperature)
        self.temperature = self.temperature_schedule(1.0)
        if self.action_noise is None and isinstance(self.action_space, spaces.Box) and self.exploration_noise > 0:
            shape, sigma = self.action_space.shape, self.exploration_noise
            noise_class = NormalActionNoise if self.noise_type == "normal" else OrnsteinUhlenbeckActionNoise
            self.action_noise = noise_class(np.zeros(shape, np.float32), sigma * np.ones(shape, np.float32))

    def _create_aliases(self) -> None:
        self.actor, self.actor_target = self.policy.actor, self.policy.actor_target
        self.critic, self.critic_target = self.policy.critic, self.policy.critic_target

    # -- the update -----------------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        policy = self.policy
        policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        critic_losses, actor_losses = [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            features, next_features = policy.features(data.observations), policy.features(data.next_observations)
            context = policy.critic_context(features.detach(), data.states)
            actions = policy.buffer_actions(data.actions)  # (B, N, A)

            # Critics: y_i = r_i + gamma * (1 - d_i) * Q'_i(x', mu'_1(o'_1), ..., mu'_N(o'_N))
            with th.no_grad():
                next_outputs = policy.actor_outputs(self.actor_target, next_features)
                next_actions = policy.differentiable_actions(next_outputs, self.temperature, self.gumbel_estimator)
                next_context = policy.critic_context(next_features, data.next_states)
                next_q = policy.q_values(self.critic_target, next_context, next_actions.transpose(0, 1))
                target_q = data.agent_rewards.T + (1.0 - data.agent_dones.T) * self.gamma * next_q
            q = policy.q_values(self.critic, context, actions)
            critic_loss = (q - target_q).pow(2).mean(dim=1)  # one loss per agent
            self.critic.optimizer.zero_grad()
            critic_loss.sum().backward()
            if self.max_grad_norm is not None:
                clip_grad_norm_per_member(self.critic.parameters(), self.max_grad_norm)
            self.critic.optimizer.step()

            # Actors: maximise Q_i(x, a_1, ..., mu_i(o_i), ..., a_N), the others' actions from the buffer
            outputs = policy.actor_outputs(self.actor, features)
            own_actions = policy.differentiable_actions(outputs, self.temperature, self.gumbel_estimator)
            self.critic.requires_grad_(False)
            actor_q = policy.q_values(self.critic, context, actions, own_actions=own_actions)
            self.critic.requires_grad_(True)
            mask = policy.act_mask[:, None].float()
            output_l2 = (outputs.pow(2) * mask).sum(dim=(1, 2)) / mask.sum(dim=(1, 2)) / outputs.shape[1]
            actor_loss = -actor_q.mean(dim=1) + self.actor_reg * output_l2
            self.actor.optimizer.zero_grad()
            actor_loss.sum().backward()
            if self.max_grad_norm is not None:
                clip_grad_norm_per_member(self.actor.parameters(), self.max_grad_norm)
            self.actor.optimizer.step()

            polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
            polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
            critic_losses.append(critic_loss.detach())
            actor_losses.append(actor_loss.detach())
        self._record_losses(th.stack(critic_losses).mean(0), th.stack(actor_losses).mean(0))

    # -- logging --------------------------------------------------------------------------------
    def _record_losses(self, critic_losses: th.Tensor, actor_losses: th.Tensor) -> None:
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/critic_loss", critic_losses.mean().item())
        self.logger.record("train/actor_loss", actor_losses.mean().item())
        for name, critic_loss, actor_loss in zip(
            self.agent_spec.names, critic_losses.tolist(), actor_losses.tolist(), strict=True
        ):
            self.logger.record(f"train/critic_loss/{name}", critic_loss)
            self.logger.record(f"train/actor_loss/{name}", actor_loss)
        if self.agent_spec.discrete:
            self.logger.record("train/temperature", self.temperature)

    def _on_step(self) -> None:
        self.temperature = self.temperature_schedule(self._current_progress_remaining)

    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ):
        if reset_num_timesteps or not hasattr(self, "agent_ep_info_buffer"):
            self.agent_ep_info_buffer: deque[dict[str, Any]] = deque(maxlen=self._stats_window_size)
        return super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        super()._update_info_buffer(infos, dones)
        for info in infos:
            if "agent_episode_returns" in info:
                self.agent_ep_info_buffer.append(
                    {"returns": info["agent_episode_returns"], "metrics": info.get("metrics", {})}
                )

    def dump_logs(self) -> None:
        if getattr(self, "agent_ep_info_buffer", None):
            returns = np.mean([ep["returns"] for ep in self.agent_ep_info_buffer], axis=0)
            for name, value in zip(self.agent_spec.names, returns, strict=True):
                self.logger.record(f"rollout/ep_rew_mean/{name}", float(value))
            for key in self.agent_ep_info_buffer[-1]["metrics"]:
                values = [ep["metrics"][key] for ep in self.agent_ep_info_buffer if key in ep["metrics"]]
                self.logger.record(f"rollout/{key}", safe_mean(values))
        super().dump_logs()

    # -- guards ---------------------------------------------------------------------------------
    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        if not (np.isfinite(new_obs).all() and np.isfinite(reward).all()):
            agent_has_nan = ~np.isfinite(new_obs).all(axis=(0, 2))
            which = np.nonzero(agent_has_nan)[0]
            culprit = f"agent {self.agent_spec.names[which[0]]!r}" if len(which) else "the team reward"
            raise ValueError(
                f"A NaN or inf reached the learner from {culprit}. Fix the env, or find the step with "
                "stable_baselines3.common.vec_env.VecCheckNan."
            )
        super()._store_transition(replay_buffer, buffer_action, new_obs, reward, dones, infos)

    # -- saving ---------------------------------------------------------------------------------
    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "actor",
            "critic",
            "actor_target",
            "critic_target",
            "temperature_schedule",
            "agent_ep_info_buffer",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer", "critic.optimizer"], []

    def save(
        self, path: str | pathlib.Path, exclude: list[str] | None = None, include: list[str] | None = None
    ) -> None:
        """Save the model atomically (a temporary file renamed into place): a crash never
        leaves a truncated file where a good checkpoint was."""
        write_atomically(path, "zip", lambda target: super(MADDPG, self).save(target, exclude, include))

    def save_replay_buffer(self, path: str | pathlib.Path) -> None:
        write_atomically(path, "pkl", lambda target: super(MADDPG, self).save_replay_buffer(target))

    @classmethod
    def load(cls, path: str | pathlib.Path, env: GymEnv | None = None, **kwargs: Any):  # type: ignore[override]
        """Load a model; a model/env mismatch or a corrupt file raises a clear ``ValueError``."""
        data = read_saved_data(path, kwargs.get("custom_objects"))
        if env is not None:
            check_agent_spec(data.get("agent_spec"), cls._agent_spec_of(cls._wrap_env(env, 0)))
        return super().load(path, env=env, **kwargs)

    def learn(
        self: SelfMADDPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "MADDPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMADDPG:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )
