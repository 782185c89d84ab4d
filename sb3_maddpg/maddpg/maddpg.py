"""MADDPG: Multi-Agent Deep Deterministic Policy Gradient (Lowe et al., 2017)."""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple, TypeVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise, OrnsteinUhlenbeckActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from torch import nn

from sb3_maddpg.common import validation
from sb3_maddpg.common.batched import clip_grad_norm_per_member
from sb3_maddpg.common.buffers import MultiAgentReplayBufferSamples
from sb3_maddpg.common.ensembles import sub_policy_mean
from sb3_maddpg.common.finished_agents import (
    alive_after,
    as_mean_weights,
    mask_actions,
    masked_mean,
    value_row_weights,
)
from sb3_maddpg.common.off_policy_algorithm import MultiAgentOffPolicyAlgorithm
from sb3_maddpg.common.persistence import SavedAttributes
from sb3_maddpg.common.schedules import make_schedule
from sb3_maddpg.envs.joint_env import AgentSpec
from sb3_maddpg.maddpg.logging import LossRecording
from sb3_maddpg.maddpg.policies import MADDPGPolicy

SelfMADDPG = TypeVar("SelfMADDPG", bound="MADDPG")


class UpdateBatch(NamedTuple):
    """A sampled batch as the update's steps read it: ``features`` ``(B, N, F)`` (the actors' inputs), the
    critics' ``context``, which the critic and actor steps share, the buffer's joint ``actions`` ``(B, N, A)``
    in the critics' encoding, and ``(B, N)`` ``alive`` flags (agents that finish early) and ``sub_policies``
    (ensembles), each ``None`` when unused."""

    features: th.Tensor
    context: th.Tensor
    actions: th.Tensor
    alive: th.Tensor | None
    sub_policies: th.Tensor | None


class MADDPG(LossRecording, MultiAgentOffPolicyAlgorithm):
    """Multi-Agent DDPG: decentralised actors, centralised critics (Lowe et al., 2017).

    Paper: https://arxiv.org/abs/1706.02275. Each agent ``i`` has an actor ``mu_i(o_i)`` and a
    critic ``Q_i(x, a_1, ..., a_N)`` trained on its own reward, so cooperative, competitive and
    mixed tasks all work. The env is a joint env (see :class:`~sb3_maddpg.envs.JointEnv`):
    observations ``(N, obs_dim)``, actions ``(N, act_dim)`` or ``MultiDiscrete``.

    :param policy: the policy model (``"MlpPolicy"``)
    :param env: the joint env (or its registered id)
    :param learning_rate: learning rate of actors and critics: a float, a schedule of the remaining
        progress, or a string such as ``"lin_1e-2_1e-3"`` (as ``gumbel_temperature``)
    :param buffer_size: replay buffer size (transitions)
    :param learning_starts: env steps of uniform random actions before learning starts
    :param batch_size: minibatch size of each update
    :param tau: the soft (Polyak) update coefficient of the target networks
    :param gamma: the discount factor
    :param train_freq: update every ``train_freq`` steps, or a tuple ``(n, "step"|"episode")``
    :param gradient_steps: gradient steps per update (``-1``: as many as env steps collected)
    :param exploration_noise: the std (scalar, in the [-1, 1] action scale) of the exploration
        noise for continuous actions; ignored for discrete and simplex actions
        (``policy_kwargs=dict(simplex_actions=True)``), which explore by Gumbel sampling
    :param noise_type: ``"normal"`` or ``"ornstein-uhlenbeck"``
    :param action_noise: an explicit SB3 action noise, shaped like the joint action
        (overrides ``exploration_noise``)
    :param gumbel_estimator: discrete and simplex actions: ``"soft"`` (the paper), ``"straight_through"``,
        ``"gumbel_rao"`` or ``"gapped_straight_through"`` (see :mod:`~sb3_maddpg.common.gumbel`)
    :param gumbel_temperature: the Gumbel-softmax temperature: a float, a schedule of the
        remaining progress, or a string such as ``"lin_1.0_0.5"`` or ``"exp_1.0_0.5"`` (see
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
    :param gumbel_estimator_kwargs: options of the estimator: ``n_samples`` (``"gumbel_rao"``,
        default 10) or ``gap`` (``"gapped_straight_through"``, default 1.0)
    :param n_sub_policies: policy ensembles: K sub-policies per agent, one drawn per agent at every
        episode start, each trained on the transitions it acted in (1: no ensemble)
    :param sub_policy_per_team: ensembles: agents of one team (``AgentSpec.teams``) draw one
        shared index, so sub-policy ``k`` of a team always plays together
    :param infer_policies: each agent fits models of the other agents' policies from their
        actions, and its critic's target uses those models instead of the true target policies
    :param inference_entropy_weight: ``lambda``, the entropy bonus of the inferred-policy fit
    :param target_policy_noise: TD3's target policy smoothing for ``tanh`` actions: the std of
        the Gaussian noise added to the target actions in the critics' target (0: none, the paper;
        discrete and simplex target actions are Gumbel samples already)
    :param target_noise_clip: the bound of that noise's absolute value
    :param policy_delay: update the actors and the target networks once every ``policy_delay``
        critic updates (TD3's delayed policy updates; 1: every update, the paper)
    :param _init_setup_model: build the networks now (``load`` passes ``False``)
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MADDPGPolicy}
    policy: MADDPGPolicy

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
        target_policy_noise: float = 0.0,
        target_noise_clip: float = 0.5,
        policy_delay: int = 1,
        _init_setup_model: bool = True,
    ) -> None:
        validation.check_algorithm_arguments(locals())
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
        self.target_policy_noise, self.target_noise_clip = target_policy_noise, target_noise_clip
        self.policy_delay = int(policy_delay)
        self.exploration_noise, self.noise_type = exploration_noise, noise_type
        self.gumbel_estimator, self.gumbel_temperature = gumbel_estimator, gumbel_temperature
        self.gumbel_estimator_kwargs = dict(gumbel_estimator_kwargs or {})
        self.max_grad_norm, self.actor_reg = max_grad_norm, actor_reg
        self.n_sub_policies, self.sub_policy_per_team = int(n_sub_policies), sub_policy_per_team
        self.infer_policies, self.inference_entropy_weight = infer_policies, inference_entropy_weight
        self.agent_spec: AgentSpec | None = None
        if _init_setup_model:
            self._setup_model()

    # -- set-up -------------------------------------------------------------------------------
    def _setup_model(self) -> None:
        if isinstance(self.learning_rate, str):  # given to the constructor, or to load() (rl-zoo3's -i)
            self.learning_rate = make_schedule(self.learning_rate)
        super()._setup_model()
        self._create_aliases()
        validation.check_action_noise(self.action_noise, self.policy.gaussian_exploration, self.action_space)
        self.temperature_schedule = make_schedule(self.gumbel_temperature)
        if "temperature" not in vars(self):  # a loaded model keeps the temperature it was saved with
            self.temperature = self.temperature_schedule(1.0)
        if self.action_noise is None and self.policy.gaussian_exploration and self.exploration_noise > 0:
            shape, sigma = self.action_space.shape, self.exploration_noise
            noise_class = NormalActionNoise if self.noise_type == "normal" else OrnsteinUhlenbeckActionNoise
            self.action_noise = noise_class(np.zeros(shape, np.float32), sigma * np.ones(shape, np.float32))

    def _algorithm_policy_kwargs(self) -> dict[str, Any]:
        """The options the algorithm owns but the policy builds networks for (only when on, so the
        policy_kwargs of a default model stay as they were); ``policy_kwargs`` may not contradict them
        (:func:`~sb3_maddpg.common.validation.check_algorithm_options`)."""
        owned = {"n_sub_policies": (self.n_sub_policies, 1), "infer_policies": (self.infer_policies, False)}
        return {name: value for name, (value, default) in owned.items() if value != default}

    def _create_aliases(self) -> None:
        self.actor, self.actor_target = self.policy.actor, self.policy.actor_target
        self.critic, self.critic_target = self.policy.critic, self.policy.critic_target
        # Every (online, target) parameter pair, listed once: one Polyak step per update covers them all.
        pairs = [(self.critic, self.critic_target), (self.actor, self.actor_target)]
        if self.infer_policies:
            pairs.append((self.policy.inferred, self.policy.inferred_target))
        self._online_params = [p for online, _ in pairs for p in online.parameters()]
        self._target_params = [p for _, target in pairs for p in target.parameters()]
        # Per optimised network, listed once rather than per gradient step: its own (batched) parameters,
        # whose gradients are clipped per member (an encoder its optimizer also steps has no member axis).
        self._clipped_params = {network: list(network.parameters()) for network in self.policy.online_networks}

    # -- the update -----------------------------------------------------------------------------
    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate(self._optimizers())
        # How discrete actions are made differentiable (ignored for continuous actions).
        gumbel = dict(temperature=self.temperature, estimator=self.gumbel_estimator, **self.gumbel_estimator_kwargs)
        critic_losses, actor_losses, inference_losses, inference_errors = [], [], [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env, team=False)
            batch = self._update_batch(data)
            if self.infer_policies:
                inference_loss, inferred = self._inference_step(batch)
            target_q = self._target_q_values(data, gumbel)
            critic_losses.append(self._critic_step(batch, target_q))
            if self._n_updates % self.policy_delay != 0:  # TD3's delayed policy updates
                continue
            actor_loss, outputs = self._actor_step(batch, gumbel)
            self._update_targets()
            actor_losses.append(actor_loss)
            if self.infer_policies:
                inference_losses.append(inference_loss)
                inference_errors.append(self.policy.inferred.error(inferred, outputs))
        # Per agent: the mean over the updates and over the agent's critics.
        critic_loss_means = th.stack(critic_losses).mean(dim=(0, 1)).expand(self.agent_spec.n_agents)
        self._record_losses(critic_loss_means, th.stack(actor_losses).mean(0) if actor_losses else None)
        if self.infer_policies and inference_errors:
            self._record_inference(th.stack(inference_losses).mean(0), th.stack(inference_errors).mean(0))

    def _update_batch(self, data: MultiAgentReplayBufferSamples) -> UpdateBatch:
        """What the critic, actor and inference steps read of a sampled batch."""
        features = self.policy.features(data.observations)
        alive = data.agent_alive  # (B, N) once an agent finished early (common/finished_agents), else None
        return UpdateBatch(
            features=features,
            context=self.critic.context(features.detach(), data.states, alive),
            actions=mask_actions(self.policy.buffer_actions(data.actions), alive),
            alive=alive,
            sub_policies=data.sub_policies,
        )

    def _inference_step(self, batch: UpdateBatch) -> tuple[th.Tensor, th.Tensor]:
        """Inferred policies: agent i fits mu_hat_i^j to agent j's actions, for every pair i != j, maximising
        log mu_hat_i^j(a_j | o_j) + lambda * H(mu_hat_i^j).

        :return: each pair's loss and the inferred policies' outputs, detached
        """
        inferred_policies = self.policy.inferred
        inference_loss, inferred = inferred_policies.fit_loss(
            batch.features.detach(), batch.actions, batch.alive, self.inference_entropy_weight
        )
        self._gradient_step(inferred_policies, inference_loss)
        return inference_loss.detach(), inferred.detach()

    @th.no_grad()
    def _target_q_values(self, data: MultiAgentReplayBufferSamples, gumbel: dict[str, Any]) -> th.Tensor:
        """The critics' target y_i = r_i + gamma * (1 - d_i) * Q'_i(x', mu'_1(o'_1), ..., mu'_N(o'_N)).

        With n_critics > 1, Q'_i is the minimum over agent i's target critics (clipped double-Q); with
        inferred policies, critic i sees its models mu_hat'_i^j(o'_j) in place of mu'_j, j != i; a team
        critic has one row, the team's.

        :return: ``(N, B)``, a team critic's ``(1, B)``
        """
        policy = self.policy
        next_features = policy.features(data.next_observations)
        next_actions = policy.differentiable_actions(self.actor_target(next_features, data.sub_policies), **gumbel)
        if self.target_policy_noise > 0 and policy.gaussian_exploration:
            next_actions = self._smoothed(next_actions)
        next_alive = None if data.agent_alive is None else alive_after(data.agent_alive, data.agent_dones)
        next_actions = mask_actions(next_actions.transpose(0, 1), next_alive)
        next_context = self.critic_target.context(next_features, data.next_states, next_alive)
        if self.infer_policies:
            per_critic_actions = policy.inferred_target.joint_actions(next_features, next_actions, **gumbel)
            next_q = self.critic_target.forward_per_critic_actions(next_context, per_critic_actions)
        else:
            next_q = self.critic_target(next_context, next_actions)
        rewards, dones = (self.critic.value_rows(rows.T) for rows in (data.agent_rewards, data.agent_dones))
        return rewards + (1.0 - dones) * self.gamma * next_q.min(dim=0).values

    def _smoothed(self, target_actions: th.Tensor) -> th.Tensor:
        """TD3's target policy smoothing of ``tanh`` target actions ``(N, B, A)``: clipped Gaussian noise."""
        noise = th.randn_like(target_actions) * self.target_policy_noise
        noise = noise.clamp(-self.target_noise_clip, self.target_noise_clip)
        return self.policy.mask_actions((target_actions + noise).clamp(-1.0, 1.0), self.policy.act_mask[:, None])

    def _critic_step(self, batch: UpdateBatch, target_q: th.Tensor) -> th.Tensor:
        """One step of every critic towards ``target_q``; finished agents' rows weigh 0.

        :return: the loss of each critic and value row, detached
        """
        q = self.critic(batch.context, batch.actions)  # (n_critics, N, B), a team critic's (n_critics, 1, B)
        weights = None if batch.alive is None else value_row_weights(batch.alive, self.critic.n_value_rows)
        critic_loss = masked_mean((q - target_q).pow(2), weights)
        self._gradient_step(self.critic, critic_loss)
        return critic_loss.detach()

    def _actor_step(self, batch: UpdateBatch, gumbel: dict[str, Any]) -> tuple[th.Tensor, th.Tensor]:
        """One step of every actor: maximise Q_i(x, a_1, ..., mu_i(o_i), ..., a_N), the others' actions from
        the buffer, with an L2 penalty on mu_i's pre-activation output.

        Ensembles: each sub-policy on the rows it acted in, averaged over the agent's K sub-policies.

        :return: each agent's loss and the actors' outputs, detached
        """
        outputs = self.actor(batch.features, batch.sub_policies)
        own_actions = self.policy.differentiable_actions(outputs, **gumbel)
        actor_q = self.critic.q1_forward(batch.context, batch.actions, own_actions)  # no critic weight gradients
        actor_rows = -actor_q + self.actor_reg * self.policy.output_l2(outputs)  # (N, B); finished rows weigh 0
        actor_rows = actor_rows if batch.alive is None else actor_rows * as_mean_weights(batch.alive.T)
        actor_loss = sub_policy_mean(actor_rows, batch.sub_policies, self.n_sub_policies)
        self._gradient_step(self.actor, actor_loss)
        return actor_loss.detach(), outputs.detach()

    @th.no_grad()
    def _update_targets(self) -> None:
        """Polyak: theta' <- theta' + tau * (theta - theta'), for critics, actors (and inferred policies)."""
        for target, online in zip(self._target_params, self._online_params, strict=True):
            target.lerp_(online, self.tau)

    def _gradient_step(self, module: nn.Module, losses: th.Tensor) -> None:
        """One optimizer step on the sum of the members' losses, each member's gradient norm clipped alone."""
        module.optimizer.zero_grad(set_to_none=True)
        losses.sum().backward()
        if self.max_grad_norm is not None:
            clip_grad_norm_per_member(self._clipped_params[module], self.max_grad_norm)
        module.optimizer.step()

    def _optimizers(self) -> list[th.optim.Optimizer]:
        return [network.optimizer for network in self.policy.online_networks]

    def _on_step(self) -> None:
        self.temperature = self.temperature_schedule(self._current_progress_remaining)

    def _prepare_policy_to_act(self, sub_policies: np.ndarray | None) -> None:
        """Also the current (or loaded) Gumbel-softmax temperature of simplex actions."""
        super()._prepare_policy_to_act(sub_policies)
        self.policy.temperature = self.temperature

    # -- saving ---------------------------------------------------------------------------------
    saved_attributes: ClassVar[SavedAttributes] = SavedAttributes(
        excluded=(
            *("actor", "critic", "actor_target", "critic_target"),  # aliases of the policy's networks
            *("_online_params", "_target_params", "_clipped_params"),  # made again by _create_aliases
            "temperature_schedule",  # made again from gumbel_temperature
        )
    )

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        modules = ["policy", "actor.optimizer", "critic.optimizer"]
        return [*modules, "policy.inferred.optimizer"] if self.infer_policies else modules, []

    def learn(
        self: SelfMADDPG,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "MADDPG",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfMADDPG:
        validation.check_learn_arguments(total_timesteps, log_interval)
        return super().learn(total_timesteps, callback, log_interval, tb_log_name, reset_num_timesteps, progress_bar)
