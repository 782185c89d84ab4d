"""MADDPG's policy: every agent's actor and centralised critic, batched over agents."""

from __future__ import annotations

from typing import Any

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_maddpg.common.ensembles import EnsembleActor
from sb3_maddpg.common.gumbel import MASKED_LOGIT, sample_categorical, sample_gumbel_softmax
from sb3_maddpg.common.policies import BaseCritic, BatchedActor, CentralisedCritic
from sb3_maddpg.envs.joint_env import AgentSpec
from sb3_maddpg.maddpg.opponent_models import InferredPolicies

CRITIC_INPUTS = ("auto", "observations", "state")


def _split_net_arch(net_arch: list[int] | dict[str, list[int]] | None) -> tuple[list[int], list[int]]:
    if net_arch is None:
        return [64, 64], [64, 64]
    if isinstance(net_arch, dict):
        return list(net_arch.get("pi", [64, 64])), list(net_arch.get("qf", [64, 64]))
    return list(net_arch), list(net_arch)


def _simplex_in_action_scale(probabilities: th.Tensor) -> th.Tensor:
    """Probability vectors in the [-1, 1] scale of the buffer and of ``tanh`` actions; SB3's ``predict``
    maps them back to ``Box(0, 1)``."""
    return 2.0 * probabilities - 1.0


class MADDPGPolicy(BasePolicy):
    """Decentralised actors ``mu_i(o_i)`` and critics ``Q_i(x, a_1..a_N)`` for all agents.

    The N actors form one :class:`~sb3_maddpg.common.policies.BatchedActor` and the N critics one
    :class:`~sb3_maddpg.common.policies.CentralisedCritic`, built by
    :meth:`make_actor` and :meth:`make_critic` as in SB3's ``TD3Policy``; action selection and every
    update are one pass per network group.
    Observations arrive padded as ``(batch, N, max_obs_dim)``; padded action dims are masked
    to zero (continuous) or to zero probability (discrete).

    :param observation_space: the joint observation space ``Box(N, max_obs_dim)``
    :param action_space: the joint action space ``Box(N, max_act_dim)`` or ``MultiDiscrete``
    :param lr_schedule: learning-rate schedule (the same for actors and critics)
    :param agent_spec: the agents' true sizes; inferred from the spaces when ``None``
    :param net_arch: hidden sizes, a list for both networks or ``dict(pi=[...], qf=[...])``
    :param activation_fn: activation between hidden layers
    :param critic_branch_size: when set, each critic has separate state and action branches of
        this width, concatenated before ``qf`` (the rover paper's critic)
    :param critic_input: what the centralised critic sees besides the actions: ``"observations"``
        (all agents' observations, the paper's ``x``), ``"state"`` (the env's global state) or
        ``"auto"`` (the state when the env offers one)
    :param observation_encoder: a module mapping ``(..., obs_dim)`` observations to features
        (for example a pretrained :mod:`~sb3_maddpg.autoencoder` encoder), applied for
        every agent before the actor and the critic; ``None`` uses the raw observations
    :param train_encoder: fine-tune the encoder with the actor's loss (else it stays frozen)
    :param share_parameters: one actor and one critic shared by all agents, each fed a one-hot
        agent id besides its inputs (homogeneous agents only: equal observation and action sizes)
    :param n_sub_policies: K, the sub-policies per agent of a policy ensemble (the algorithm's
        ``n_sub_policies`` sets it); the K x N actors are one batched network
    :param infer_policies: also build each agent's approximations of the other agents'
        policies (the algorithm's ``infer_policies`` sets it), see
        :mod:`~sb3_maddpg.maddpg.opponent_models`
    :param n_critics: critics per agent (TD3's clipped double-Q, as in MATD3): each agent's critic
        target takes the minimum over its ``n_critics`` target critics, and its actor follows the
        first critic; 1 is the paper's single critic
    :param simplex_actions: ``Box(0, 1)`` actions as probability vectors, the way the paper's
        released code acts on MPE's discrete moves: each actor outputs logits, the env receives
        ``softmax(logits)`` (deterministic) or a Gumbel-softmax sample at the algorithm's
        temperature (exploration; also the critics' targets and the actor update), and mpe2's
        continuous actions execute the vector as a mix of forces; ``False``: ``tanh`` outputs
    :param team_critic: for tasks whose agents all get one shared reward (speaker-listener): one
        centralised critic (``n_critics`` of them) for the team instead of one per agent. Every
        agent's ``Q_i`` is then the same function, so the N critics of the paper would all learn
        it; one learns it at 1/N of the cost, and each actor still follows it with only its own
        action replaced, as in MADDPG's update. The first update raises an error if the agents'
        rewards differ. With ``share_parameters`` the actors are shared; the team critic needs no
        agent id
    :param optimizer_class: optimizer class for actors and critics
    :param optimizer_kwargs: extra optimizer arguments
    """

    #: Whether each critic sees every agent (:meth:`make_critic` builds a centralised critic), else only
    #: its own (IDDPG's policy).
    centralised_critic: bool = True

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box | spaces.MultiDiscrete,
        lr_schedule: Schedule,
        agent_spec: AgentSpec | None = None,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        critic_branch_size: int | None = None,
        critic_input: str = "auto",
        observation_encoder: nn.Module | None = None,
        train_encoder: bool = False,
        share_parameters: bool = False,
        n_sub_policies: int = 1,
        infer_policies: bool = False,
        n_critics: int = 1,
        simplex_actions: bool = False,
        team_critic: bool = False,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ) -> None:
        if optimizer_kwargs is None and optimizer_class is th.optim.Adam:
            # The fused kernel saves about a millisecond per update on small CPU networks.
            optimizer_kwargs = {"fused": True}
        super().__init__(
            observation_space,
            action_space,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            squash_output=isinstance(action_space, spaces.Box),
        )
        if critic_input not in CRITIC_INPUTS:
            raise ValueError(f"critic_input must be one of {CRITIC_INPUTS}, got {critic_input!r}.")
        self.agent_spec = agent_spec or AgentSpec.from_spaces(observation_space, action_space)
        self.net_arch, self.activation_fn = net_arch, activation_fn
        self.critic_branch_size, self.critic_input = critic_branch_size, critic_input
        self.observation_encoder, self.train_encoder = observation_encoder, train_encoder
        self.discrete = self.agent_spec.discrete
        self.n_agents, self.act_dim = self.agent_spec.n_agents, self.agent_spec.max_act_dim
        self.share_parameters = share_parameters
        self.n_sub_policies = n_sub_policies
        self.infer_policies = infer_policies
        self.n_critics = n_critics
        self.simplex_actions = simplex_actions
        self.team_critic = team_critic
        #: The Gumbel-softmax temperature of stochastic simplex actions; the algorithm's predict sets it.
        self.temperature = 1.0
        self._check_options()
        if observation_encoder is not None:
            observation_encoder.requires_grad_(train_encoder).train(train_encoder)
        act_mask = th.zeros(self.n_agents, self.act_dim, dtype=th.bool)
        for i, dim in enumerate(self.agent_spec.act_dims):
            act_mask[i, :dim] = True
        self.register_buffer("act_mask", act_mask)
        #: No agent has padded action dims, so masking them is skipped (``x * 1.0`` is ``x`` exactly).
        self.actions_unpadded = bool(act_mask.all())
        #: The sub-policy of each agent that :meth:`_predict` acts with, ``(rows, N)`` (ensembles);
        #: the algorithm sets it, ``None`` draws one per row and agent.
        self.sub_policy_indices: th.Tensor | None = None
        self._build(lr_schedule)

    def _check_options(self) -> None:
        spec = self.agent_spec
        if self.share_parameters and (len(set(spec.obs_dims)) > 1 or len(set(spec.act_dims)) > 1):
            raise ValueError(
                "share_parameters=True needs homogeneous agents (one network serves them all), but the agents "
                f"differ: obs dims {dict(zip(spec.names, spec.obs_dims, strict=True))}, action dims "
                f"{dict(zip(spec.names, spec.act_dims, strict=True))}. Use share_parameters=False (one network "
                "per agent, batched)."
            )
        if int(self.n_critics) != self.n_critics or self.n_critics < 1:
            raise ValueError(f"n_critics must be a positive integer (2: clipped double-Q), got {self.n_critics!r}.")
        if self.simplex_actions:
            self._check_simplex_actions()
        if self.team_critic and not self.centralised_critic:
            raise ValueError(
                f"team_critic=True is one centralised critic for the team, but {type(self).__name__}'s critics "
                "see only their own agent. Use MADDPG."
            )
        if self.team_critic and self.critic_branch_size is not None:
            raise ValueError(
                "team_critic=True is one centralised MLP critic for the team, but critic_branch_size is set (a "
                "branched critic per agent). Use critic_branch_size=None."
            )
        if self.team_critic and self.infer_policies:
            raise ValueError(
                "team_critic=True does not combine with infer_policies=True: each agent's critic target uses "
                "its own models of the others, so the critics differ. Use team_critic=False."
            )
        if self.infer_policies and not self.centralised_critic:
            raise ValueError(
                "infer_policies=True replaces the other agents' policies in a centralised critic's target; "
                f"{type(self).__name__}'s critics see only their own agent. Use MADDPG for inferred policies."
            )

    def _check_simplex_actions(self) -> None:
        if self.discrete or self.infer_policies:
            what = "Discrete actions (they are sampled one-hot already)" if self.discrete else "infer_policies=True"
            raise ValueError(
                f"simplex_actions=True is for Box(0, 1) actions and does not combine with {what}: "
                "use simplex_actions=False."
            )
        for i, (name, dim) in enumerate(zip(self.agent_spec.names, self.agent_spec.act_dims, strict=True)):
            low, high = self.action_space.low[i, :dim], self.action_space.high[i, :dim]
            if not ((low == 0).all() and (high == 1).all()):
                raise ValueError(
                    f"simplex_actions=True needs every agent's actions in Box(0, 1) (probability vectors, as "
                    f"mpe2's continuous actions), but {name!r} has bounds [{low.min()}, {high.max()}]. "
                    "Use simplex_actions=False (tanh actions)."
                )

    @property
    def gaussian_exploration(self) -> bool:
        """Whether the actions are ``tanh`` outputs, explored (and smoothed) with Gaussian noise."""
        return not (self.discrete or self.simplex_actions)

    @classmethod
    def critic_uses_state(cls, agent_spec: AgentSpec, critic_input: str = "auto") -> bool:
        """Whether the critics read the env's global state (which the replay buffer must then keep)."""
        has_state = agent_spec.state_dim is not None
        if critic_input == "state" and not has_state:
            raise ValueError(
                "critic_input='state' but the env offers no global state (no state_space/state()): "
                "use critic_input='observations'."
            )
        return cls.centralised_critic and (critic_input == "state" or (critic_input == "auto" and has_state))

    @property
    def uses_state(self) -> bool:
        return self.critic_uses_state(self.agent_spec, self.critic_input)

    @property
    def feature_dim(self) -> int:
        if self.observation_encoder is None:
            return self.agent_spec.max_obs_dim
        return int(self.observation_encoder.latent_dim)

    def _build(self, lr_schedule: Schedule) -> None:
        pi_arch, qf_arch = _split_net_arch(self.net_arch)
        self.actor = self.make_actor(pi_arch)
        self.actor_target = self.make_actor(pi_arch)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic = self.make_critic(qf_arch)
        self.critic_target = self.make_critic(qf_arch)
        self.critic_target.load_state_dict(self.critic.state_dict())
        actor_params = list(self.actor.parameters())
        if self.observation_encoder is not None and self.train_encoder:
            actor_params += list(self.observation_encoder.parameters())
        self.actor.optimizer = self.optimizer_class(actor_params, lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic.optimizer = self.optimizer_class(
            self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
        self.actor_target.requires_grad_(False)
        self.critic_target.requires_grad_(False)
        if self.infer_policies:
            self.inferred = self.make_inferred(pi_arch)
            self.inferred_target = self.make_inferred(pi_arch)
            self.inferred_target.load_state_dict(self.inferred.state_dict())
            self.inferred.optimizer = self.optimizer_class(
                self.inferred.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )
            self.inferred_target.requires_grad_(False)
        #: The networks with an optimizer (a plain tuple: not registered again as submodules).
        self.online_networks = (
            (self.actor, self.critic, self.inferred) if self.infer_policies else (self.actor, self.critic)
        )

    def make_actor(self, net_arch: list[int]) -> BatchedActor:
        """Every agent's actor (:class:`~sb3_maddpg.common.ensembles.EnsembleActor` for policy ensembles)."""
        arguments = (self.n_agents, self.feature_dim, self.act_dim, net_arch, self.activation_fn, self.share_parameters)
        if self.n_sub_policies > 1:
            return EnsembleActor(*arguments, n_sub_policies=self.n_sub_policies)
        return BatchedActor(*arguments)

    def make_critic(self, net_arch: list[int]) -> BaseCritic:
        """Every agent's centralised critics."""
        return CentralisedCritic(
            self.n_agents,
            self.feature_dim,
            self.act_dim,
            net_arch,
            n_critics=self.n_critics,
            activation_fn=self.activation_fn,
            state_dim=self.agent_spec.state_dim if self.uses_state else None,
            share_parameters=self.share_parameters,
            branch_size=self.critic_branch_size,
            team=self.team_critic,
            alive_flags=self.agent_spec.alive_flags,
        )

    def make_inferred(self, net_arch: list[int]) -> InferredPolicies:
        """Every agent's models of the other agents' policies (``infer_policies``)."""
        return InferredPolicies(self.act_mask, self.feature_dim, self.discrete, net_arch, self.activation_fn)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            agent_spec=self.agent_spec,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            critic_branch_size=self.critic_branch_size,
            critic_input=self.critic_input,
            observation_encoder=self.observation_encoder,
            train_encoder=self.train_encoder,
            share_parameters=self.share_parameters,
            n_sub_policies=self.n_sub_policies,
            infer_policies=self.infer_policies,
            n_critics=self.n_critics,
            simplex_actions=self.simplex_actions,
            team_critic=self.team_critic,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
        )
        return data

    # -- the pieces train() is written with -------------------------------------------------
    def features(self, obs: th.Tensor) -> th.Tensor:
        """``(B, N, obs_dim)`` observations to the per-agent inputs ``(B, N, feature_dim)``."""
        if self.observation_encoder is None:
            return obs
        with th.set_grad_enabled(self.train_encoder and th.is_grad_enabled()):
            return self.observation_encoder(obs)

    def output_l2(self, outputs: th.Tensor) -> th.Tensor:
        """``(N, B)``: each row's mean squared pre-activation output over the agent's real action dims."""
        mask = self.act_mask[:, None].to(outputs.dtype)
        return (outputs.pow(2) * mask).sum(dim=-1) / mask.sum(dim=-1)

    def differentiable_actions(
        self, outputs: th.Tensor, temperature: float, estimator: str, **estimator_options: float
    ) -> th.Tensor:
        """Actions the critic can differentiate through, ``(N, B, act_dim)``, padded dims zero.

        :param estimator_options: the discrete estimator's options (``n_samples``, ``gap``)
        """
        mask = self.act_mask[:, None]
        if self.discrete or self.simplex_actions:
            sample = sample_gumbel_softmax(self.mask_logits(outputs, mask), temperature, estimator, **estimator_options)
            return sample if self.discrete else self.mask_actions(_simplex_in_action_scale(sample), mask)
        return self.mask_actions(th.tanh(outputs), mask)

    def buffer_actions(self, actions: th.Tensor) -> th.Tensor:
        """Replay-buffer actions to the critic's encoding ``(B, N, act_dim)``: one-hot or masked [-1, 1]."""
        if self.discrete:
            return F.one_hot(actions.long(), self.act_dim).to(th.float32)
        return self.mask_actions(actions.view(-1, self.n_agents, self.act_dim), self.act_mask)

    def mask_actions(self, actions: th.Tensor, mask: th.Tensor) -> th.Tensor:
        """``actions * mask``: padded action dims to zero (``mask``: ``act_mask`` shaped to broadcast)."""
        return actions if self.actions_unpadded else actions * mask

    def mask_logits(self, logits: th.Tensor, mask: th.Tensor) -> th.Tensor:
        """Padded action dims' logits to ``MASKED_LOGIT`` (zero probability)."""
        return logits if self.actions_unpadded else logits.masked_fill(~mask, MASKED_LOGIT)

    # -- SB3's interface ----------------------------------------------------------------------
    @property
    def device(self) -> th.device:
        # SB3's version walks the module tree to the first parameter, on every predict().
        act_mask = self._buffers.get("act_mask")
        return super().device if act_mask is None else act_mask.device

    def forward(self, observation: th.Tensor, deterministic: bool = True) -> th.Tensor:
        return self._predict(observation, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = True) -> th.Tensor:
        features = self.features(observation.float())
        sub_policies = self.actor.sub_policies_to_act(self.sub_policy_indices, features.shape[0])
        outputs = self.actor(features, sub_policies).transpose(0, 1)
        if self.gaussian_exploration:
            # Exploration noise is added by the algorithm, as in SB3's TD3.
            return self.mask_actions(th.tanh(outputs), self.act_mask)
        logits = self.mask_logits(outputs, self.act_mask)
        if self.discrete:
            return logits.argmax(dim=-1) if deterministic else sample_categorical(logits)
        probabilities = logits.softmax(-1) if deterministic else sample_gumbel_softmax(logits, self.temperature)
        return self.mask_actions(_simplex_in_action_scale(probabilities), self.act_mask)

    def set_training_mode(self, mode: bool) -> None:
        # SB3 calls this before every predict(): walking the module tree each env step costs more than the forward.
        if self.training == mode and all(network.training == mode for network in self.online_networks):
            return
        for network in self.online_networks:
            network.train(mode)
        if self.observation_encoder is not None:  # frozen, it always acts as in evaluation (dropout off)
            self.observation_encoder.train(mode and self.train_encoder)
        self.training = mode
