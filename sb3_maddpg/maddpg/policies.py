"""MADDPG's policy: every agent's actor and centralised critic, batched over agents."""

from __future__ import annotations

from typing import Any

import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_maddpg.common import opponent_models
from sb3_maddpg.common.batched import BatchedLinear, BatchedMLP, BranchedCritic
from sb3_maddpg.common.ensembles import select_sub_policies, sub_policy_mean
from sb3_maddpg.common.gumbel import MASKED_LOGIT, sample_categorical, sample_gumbel_softmax
from sb3_maddpg.envs.joint_env import AgentSpec

CRITIC_INPUTS = ("auto", "observations", "state")


def _split_net_arch(net_arch: list[int] | dict[str, list[int]] | None) -> tuple[list[int], list[int]]:
    if net_arch is None:
        return [64, 64], [64, 64]
    if isinstance(net_arch, dict):
        return list(net_arch.get("pi", [64, 64])), list(net_arch.get("qf", [64, 64]))
    return list(net_arch), list(net_arch)


def _first_layer(context: th.Tensor, critic_actions: th.Tensor, weight: th.Tensor, bias: th.Tensor) -> th.Tensor:
    """A critic's first layer on ``[context, actions]`` without building that concatenation.

    A centralised critic's context is every agent's observation, the same rows for all N
    critics; concatenating it with the actions would copy it N times.
    """
    context_dim = context.shape[-1]
    hidden = th.baddbmm(bias, context, weight[:, :context_dim])
    return hidden.baddbmm_(critic_actions, weight[:, context_dim:])  # in place: no copy of the (N, B, H) sum


def _rest_of_critic(critic: BatchedMLP, hidden: th.Tensor, detach: bool = False) -> th.Tensor:
    """The critic's layers after the first, on the first layer's pre-activation; ``(N, B)``.

    :param detach: use the weights without recording their gradients (the actor update's pass)
    """
    for module in list(critic)[1:]:
        if isinstance(module, BatchedLinear) and detach:
            hidden = th.baddbmm(module.bias.detach(), hidden, module.weight.detach())
        else:
            hidden = module(hidden)
    return hidden.squeeze(-1)


def _simplex_in_action_scale(probabilities: th.Tensor) -> th.Tensor:
    """Probability vectors in the [-1, 1] scale of the buffer and of ``tanh`` actions; SB3's ``predict``
    maps them back to ``Box(0, 1)``."""
    return 2.0 * probabilities - 1.0


class MADDPGPolicy(BasePolicy):
    """Decentralised actors ``mu_i(o_i)`` and critics ``Q_i(x, a_1..a_N)`` for all agents.

    The N actors form one :class:`~sb3_maddpg.common.batched.BatchedMLP` (and so do the N
    critics), so action selection and every update are one pass per network group.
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
        (for example a pretrained :mod:`~sb3_maddpg.common.autoencoder` encoder), applied for
        every agent before the actor and the critic; ``None`` uses the raw observations
    :param train_encoder: fine-tune the encoder with the actor's loss (else it stays frozen)
    :param share_parameters: one actor and one critic shared by all agents, each fed a one-hot
        agent id besides its inputs (homogeneous agents only: equal observation and action sizes)
    :param n_sub_policies: K, the sub-policies per agent of a policy ensemble (the algorithm's
        ``n_sub_policies`` sets it); the K x N actors are one batched network
    :param infer_policies: also build each agent's approximations of the other agents'
        policies (the algorithm's ``infer_policies`` sets it), see
        :mod:`~sb3_maddpg.common.opponent_models`
    :param n_critics: critics per agent (TD3's clipped double-Q, as in MATD3): each agent's critic
        target takes the minimum over its ``n_critics`` target critics, and its actor follows the
        first critic; 1 is the paper's single critic
    :param simplex_actions: ``Box(0, 1)`` actions as probability vectors, the way the paper's
        released code acts on MPE's discrete moves: each actor outputs logits, the env receives
        ``softmax(logits)`` (deterministic) or a Gumbel-softmax sample at the algorithm's
        temperature (exploration; also the critics' targets and the actor update), and mpe2's
        continuous actions execute the vector as a mix of forces; ``False``: ``tanh`` outputs
    :param optimizer_class: optimizer class for actors and critics
    :param optimizer_kwargs: extra optimizer arguments
    """

    centralised_critic = True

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
        #: The Gumbel-softmax temperature of stochastic simplex actions; the algorithm's predict sets it.
        self.temperature = 1.0
        self._check_options()
        if observation_encoder is not None:
            observation_encoder.requires_grad_(train_encoder)
        act_mask = th.zeros(self.n_agents, self.act_dim, dtype=th.bool)
        for i, dim in enumerate(self.agent_spec.act_dims):
            act_mask[i, :dim] = True
        self.register_buffer("act_mask", act_mask)
        #: No agent has padded action dims, so masking them is skipped (``x * 1.0`` is ``x`` exactly).
        self.actions_unpadded = bool(act_mask.all())
        self.register_buffer("agent_ids", th.eye(self.n_agents), persistent=False)
        if infer_policies:
            observers, others = opponent_models.agent_pairs(self.n_agents)
            self.register_buffer("pair_observers", observers, persistent=False)
            self.register_buffer("pair_others", others, persistent=False)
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
        if int(self.n_sub_policies) != self.n_sub_policies or self.n_sub_policies < 1:
            raise ValueError(f"n_sub_policies must be a positive integer, got {self.n_sub_policies!r}.")
        if int(self.n_critics) != self.n_critics or self.n_critics < 1:
            raise ValueError(f"n_critics must be a positive integer (2: clipped double-Q), got {self.n_critics!r}.")
        if self.simplex_actions:
            self._check_simplex_actions()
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

    @property
    def id_dim(self) -> int:
        """Size of the one-hot agent id that shared networks are fed (0 without sharing)."""
        return self.n_agents if self.share_parameters else 0

    def critic_context_dim(self) -> int:
        if not self.centralised_critic:
            return self.feature_dim + self.id_dim
        if self.uses_state:
            return int(self.agent_spec.state_dim) + self.id_dim
        return self.n_agents * self.feature_dim + self.id_dim

    def critic_action_dim(self) -> int:
        return self.n_agents * self.act_dim if self.centralised_critic else self.act_dim

    def _build(self, lr_schedule: Schedule) -> None:
        pi_arch, qf_arch = _split_net_arch(self.net_arch)
        # Where each critic's own agent's action enters its first layer (see _q_with_own_actions);
        # critic member k * N + i is critic k of agent i.
        agents = th.arange(self.n_agents)[:, None]
        slots = agents * self.act_dim if self.centralised_critic else th.zeros_like(agents)
        own_rows = (self.critic_context_dim() + slots + th.arange(self.act_dim)).repeat(self.n_critics, 1)
        self.register_buffer("own_action_rows", own_rows, persistent=False)
        self.register_buffer("member_index", th.arange(self.n_critics * self.n_agents)[:, None], persistent=False)
        self.actor = self._make_actor(pi_arch)
        self.actor_target = self._make_actor(pi_arch)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic = self._make_critic(qf_arch)
        self.critic_target = self._make_critic(qf_arch)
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
            self.inferred = self._make_inferred(pi_arch)
            self.inferred_target = self._make_inferred(pi_arch)
            self.inferred_target.load_state_dict(self.inferred.state_dict())
            self.inferred.optimizer = self.optimizer_class(
                self.inferred.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
            )
            self.inferred_target.requires_grad_(False)
        #: The networks with an optimizer (a plain tuple: not registered again as submodules).
        self.online_networks = (
            (self.actor, self.critic, self.inferred) if self.infer_policies else (self.actor, self.critic)
        )

    def _make_actor(self, hidden: list[int]) -> BatchedMLP:
        members = self.n_sub_policies * (1 if self.share_parameters else self.n_agents)
        return BatchedMLP(members, self.feature_dim + self.id_dim, hidden, self.act_dim, self.activation_fn)

    def _make_critic(self, hidden: list[int]) -> nn.Module:
        context, actions = self.critic_context_dim(), self.critic_action_dim()
        members = self.n_critics * (1 if self.share_parameters else self.n_agents)
        if self.critic_branch_size is not None:
            return BranchedCritic(members, context, actions, self.critic_branch_size, hidden, self.activation_fn)
        return BatchedMLP(members, context + actions, hidden, 1, self.activation_fn)

    def _make_inferred(self, hidden: list[int]) -> BatchedMLP:
        """One member per (observer, other) pair: observer i's model of agent j's policy, from o_j."""
        out = opponent_models.output_dim(self.act_dim, self.discrete)
        return BatchedMLP(len(self.pair_observers), self.feature_dim, hidden, out, self.activation_fn)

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

    def actor_outputs(self, actor: nn.Module, features: th.Tensor, sub_policies: th.Tensor | None = None) -> th.Tensor:
        """Pre-activation actor outputs ``(N, B, act_dim)``: logits, or the input of the tanh.

        :param actor: ``self.actor`` or ``self.actor_target``
        :param features: ``(B, N, feature_dim)``
        :param sub_policies: ensembles: ``(B, N)`` (or ``(1, N)``) the sub-policy each agent acts
            with in each row; all K run in the batched pass, then each row keeps its own
        """
        inputs = features.transpose(0, 1)  # (N, B, F): member i reads agent i's row
        if not self.share_parameters and self.n_sub_policies == 1:
            return actor(inputs)
        if self.share_parameters:  # one member reads every agent's row, told apart by the id
            inputs = self._with_agent_ids(inputs).flatten(0, 1).unsqueeze(0)  # (1, N * B, F + N)
        if self.n_sub_policies > 1:
            inputs = inputs.repeat(self.n_sub_policies, 1, 1)  # member k * N + i: sub-policy k of agent i
        outputs = actor(inputs).reshape(self.n_sub_policies, self.n_agents, features.shape[0], self.act_dim)
        if self.n_sub_policies == 1:
            return outputs[0]
        if sub_policies is None:
            raise ValueError("An ensemble's actor outputs need the sub-policy of each agent (sub_policies).")
        return select_sub_policies(outputs, sub_policies)

    def _with_agent_ids(self, inputs: th.Tensor) -> th.Tensor:
        """Append each agent's one-hot id to its rows: ``(N, B, D)`` -> ``(N, B, D + N)``."""
        ids = self.agent_ids[:, None, :].expand(-1, inputs.shape[1], -1)
        return th.cat([inputs, ids], dim=-1)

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

    def critic_context(self, features: th.Tensor, states: th.Tensor | None) -> th.Tensor:
        """What each critic sees besides the actions, ``(N, B, context_dim)``."""
        if not self.centralised_critic:
            context = features.transpose(0, 1)
        else:
            context = states if self.uses_state else features.flatten(1)
            context = context.unsqueeze(0).expand(self.n_agents, -1, -1)
        return self._with_agent_ids(context) if self.share_parameters else context

    def q_values(
        self,
        critic: nn.Module,
        context: th.Tensor,
        actions: th.Tensor,
        own_actions: th.Tensor | None = None,
    ) -> th.Tensor:
        """Every critic's Q-value ``(n_critics, N, B)``.

        :param critic: ``self.critic`` or ``self.critic_target``
        :param context: from :meth:`critic_context`
        :param actions: the joint action ``(B, N, act_dim)`` all critics see, or ``(N, B, N, act_dim)``
            a joint action per critic (inferred policies: each critic's own models of the others)
        :param own_actions: ``(N, B, act_dim)``: when given, critic ``i`` sees ``own_actions[i]``
            in agent ``i``'s slot instead (the actor update's ``a_i = mu_i(o_i)``); the result is then
            differentiable in ``own_actions`` only, and no critic weight receives a gradient
        """
        if own_actions is not None:
            if self._layered_per_agent(critic) and actions.dim() == 3:
                return self._q_with_own_actions(critic, context, actions, own_actions)
            critic.requires_grad_(False)
            try:
                return self._q_generic(critic, context, actions, own_actions)
            finally:
                critic.requires_grad_(True)
        return self._q_generic(critic, context, actions, None)

    def _layered_per_agent(self, critic: nn.Module) -> bool:
        """Whether ``critic`` is a plain MLP per agent, whose first layer can be split (see :func:`_first_layer`)."""
        return isinstance(critic, BatchedMLP) and not self.share_parameters

    def _per_critic(self, rows: th.Tensor) -> th.Tensor:
        """``(N, ...)`` inputs of the N agents' critics to ``(n_critics * N, ...)``, one copy per critic."""
        if self.n_critics == 1:
            return rows
        return rows.unsqueeze(0).expand(self.n_critics, *rows.shape).reshape(-1, *rows.shape[1:])

    def _critic_actions(self, actions: th.Tensor, own_actions: th.Tensor | None) -> th.Tensor:
        """The action part of each agent's critic input, ``(N, B, critic_action_dim)``."""
        if not self.centralised_critic:
            return actions.transpose(0, 1) if own_actions is None else own_actions
        if actions.dim() == 4:
            return actions.flatten(2)
        if own_actions is None:
            return actions.flatten(1).unsqueeze(0).expand(self.n_agents, -1, -1)
        own_slot = th.eye(self.n_agents, dtype=th.bool, device=actions.device).view(self.n_agents, 1, -1, 1)
        return th.where(own_slot, own_actions.transpose(0, 1).unsqueeze(0), actions.unsqueeze(0)).flatten(2)

    def _q_generic(
        self, critic: nn.Module, context: th.Tensor, actions: th.Tensor, own_actions: th.Tensor | None
    ) -> th.Tensor:
        critic_actions = self._critic_actions(actions, own_actions)
        n_rows = (self.n_critics, self.n_agents, -1)
        if self._layered_per_agent(critic):
            hidden = _first_layer(
                self._per_critic(context), self._per_critic(critic_actions), critic[0].weight, critic[0].bias
            )
            return _rest_of_critic(critic, hidden).view(n_rows)
        inputs = th.cat([context, critic_actions], dim=-1)
        if self.share_parameters:  # each shared critic reads every agent's rows (with its id in the context)
            inputs = inputs.flatten(0, 1).unsqueeze(0).expand(self.n_critics, -1, -1)
            return critic(inputs).view(n_rows)
        return critic(self._per_critic(inputs)).view(n_rows)

    def _q_with_own_actions(
        self, critic: BatchedMLP, context: th.Tensor, actions: th.Tensor, own_actions: th.Tensor
    ) -> th.Tensor:
        """The actor update's Q-values with the critic's first layer split in two.

        Its pre-activation at the buffer's joint action needs no gradient; the own slot's change,
        ``(mu_i(o_i) - a_i) W_i,own``, carries it. The backward pass then reads only the own slot's
        rows of the first layer instead of the whole centralised input, and skips every critic
        weight gradient: the part of the update that grows with N.
        """
        weight = critic[0].weight.detach()
        with th.no_grad():
            critic_actions = self._per_critic(self._critic_actions(actions, None))
            hidden = _first_layer(self._per_critic(context), critic_actions, weight, critic[0].bias)
        own_weight = weight[self.member_index, self.own_action_rows]  # (n_critics * N, act_dim, H)
        hidden = hidden + th.bmm(self._per_critic(own_actions - actions.transpose(0, 1)), own_weight)
        return _rest_of_critic(critic, hidden, detach=True).view(self.n_critics, self.n_agents, -1)

    # -- inferred policies of the other agents ------------------------------------------------
    def inferred_outputs(self, inferred: nn.Module, features: th.Tensor) -> th.Tensor:
        """``(P, B, D)``: pair ``(i, j)``'s model of agent ``j``'s policy, evaluated on ``o_j``.

        :param inferred: ``self.inferred`` or ``self.inferred_target``
        :param features: ``(B, N, feature_dim)``
        """
        return inferred(features.transpose(0, 1)[self.pair_others])

    def inferred_log_prob_and_entropy(self, outputs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """``(P, B)`` log-likelihood of agent ``j``'s buffer actions under pair ``(i, j)``'s model, and its entropy.

        :param outputs: from :meth:`inferred_outputs`
        :param actions: ``(B, N, act_dim)`` from :meth:`buffer_actions`
        """
        others_actions = actions.transpose(0, 1)[self.pair_others]
        return opponent_models.log_prob_and_entropy(outputs, others_actions, self._pair_mask(), self.discrete)

    def inferred_joint_actions(
        self,
        inferred: nn.Module,
        features: th.Tensor,
        actions: th.Tensor,
        temperature: float,
        estimator: str,
        **options,
    ) -> th.Tensor:
        """Each critic's joint action with its models of the other agents: ``(N, B, N, act_dim)``.

        Critic ``i`` keeps ``actions[:, i]`` (its own agent's action) and sees, for every other
        agent ``j``, the action of its model ``mu_hat_i^j(o_j)``.

        :param inferred: ``self.inferred`` or ``self.inferred_target``
        :param features: ``(B, N, feature_dim)``
        :param actions: ``(B, N, act_dim)`` the agents' own actions (their target policies')
        """
        outputs = self.inferred_outputs(inferred, features)
        modelled = opponent_models.approximate_actions(
            outputs, self._pair_mask(), self.discrete, temperature, estimator, **options
        )
        joint = actions.unsqueeze(0).repeat(self.n_agents, 1, 1, 1)
        joint[self.pair_observers, :, self.pair_others] = modelled
        return joint

    def inferred_error(self, outputs: th.Tensor, actor_outputs: th.Tensor) -> th.Tensor:
        """``(P,)`` distance of each model to the true policy (KL, or mean action error) on the batch.

        :param outputs: from :meth:`inferred_outputs`
        :param actor_outputs: ``(N, B, act_dim)`` the true policies' outputs on the same rows
        """
        return opponent_models.approximation_error(
            outputs, actor_outputs[self.pair_others], self._pair_mask(), self.discrete
        )

    def _pair_mask(self) -> th.Tensor:
        return self.act_mask[self.pair_others][:, None]

    def sub_policy_mean(self, values: th.Tensor, sub_policies: th.Tensor | None) -> th.Tensor:
        """``(N,)``: the mean over the batch, or with ensembles each agent's mean over its K
        sub-policies of every sub-policy's mean over the rows it acted in (the paper's ensemble
        objective); see :func:`~sb3_maddpg.common.ensembles.sub_policy_mean`."""
        return sub_policy_mean(values, sub_policies, self.n_sub_policies)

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
        sub_policies = None
        if self.n_sub_policies > 1:
            sub_policies = self.sub_policy_indices
            if sub_policies is None:
                sub_policies = th.randint(self.n_sub_policies, features.shape[:2], device=features.device)
            elif sub_policies.shape[0] not in (1, features.shape[0]):
                raise ValueError(
                    f"{sub_policies.shape[0]} rows of sub-policy indices for {features.shape[0]} observations: "
                    "set one row per observation, or a single row for all."
                )
        outputs = self.actor_outputs(self.actor, features, sub_policies).transpose(0, 1)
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
        self.training = mode
