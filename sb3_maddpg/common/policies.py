"""The networks of every agent, batched: actors and critics as modules with a ``forward``.

As in SB3's ``common/policies.py`` (``ContinuousCritic``) and ``td3/policies.py`` (``Actor``), each
network is an ``nn.Module`` the policy builds in ``make_actor`` / ``make_critic``. Here one module holds
every agent's network (see :mod:`~sb3_maddpg.common.batched`), so a forward pass serves all agents:

- :class:`BatchedActor`: the actors ``mu_i(o_i)``, member ``i`` for agent ``i``;
- :class:`CentralisedCritic`: MADDPG's critics ``Q_i(x, a_1, ..., a_N)``, member ``k * N + i`` for
  critic ``k`` of agent ``i`` (``n_critics > 1``: twin critics, as TD3 and MATD3);
- :class:`LocalCritic`: IDDPG's critics ``Q_i(o_i, a_i)``.

With ``share_parameters`` one member serves every agent, told apart by a one-hot agent id appended
to its inputs. Shapes: ``B`` rows, ``N`` agents, ``F`` features per agent, ``A`` the largest action size.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch as th
from torch import nn

from sb3_maddpg.common.batched import BatchedLinear, BatchedMLP, BranchedCritic


def with_agent_ids(inputs: th.Tensor, agent_ids: th.Tensor) -> th.Tensor:
    """Append each agent's one-hot id to its rows: ``(N, B, D)`` -> ``(N, B, D + N)``."""
    ids = agent_ids[:, None, :].expand(-1, inputs.shape[1], -1)
    return th.cat([inputs, ids], dim=-1)


def load_layers_saved_unnested(module: nn.Module, child: str) -> None:
    """Let ``module`` load state dicts written before its layers moved into its submodule ``child``.

    Models saved by sb3-maddpg 0.1.0 keep an actor's layers as ``actor.0.weight``, where they are now
    ``actor.mu.0.weight``: the hook renames such keys on load, so old files keep loading.
    """

    def nest(_module: nn.Module, state_dict: dict[str, Any], prefix: str, *_: Any) -> None:
        nested = f"{prefix}{child}."
        for key in [key for key in state_dict if key.startswith(prefix) and not key.startswith(nested)]:
            state_dict[nested + key[len(prefix) :]] = state_dict.pop(key)

    module.register_load_state_dict_pre_hook(nest)


class BatchedActor(nn.Module):
    """Every agent's deterministic actor ``mu_i(o_i)``, one batched MLP (SB3's TD3 ``Actor``, per agent).

    The actor outputs pre-activations: the policy applies ``tanh`` (continuous actions) or reads them
    as logits (discrete and simplex actions).

    :param n_agents: N
    :param feature_dim: F, the per-agent input size
    :param act_dim: A, the largest action size (smaller agents' extra outputs are masked by the policy)
    :param net_arch: hidden sizes
    :param activation_fn: activation between hidden layers
    :param share_parameters: one network for all agents, fed a one-hot agent id besides the features
    :param n_sub_policies: K copies of every network (policy ensembles: see
        :class:`~sb3_maddpg.common.ensembles.EnsembleActor`, which acts with one per agent)
    """

    def __init__(
        self,
        n_agents: int,
        feature_dim: int,
        act_dim: int,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        share_parameters: bool = False,
        n_sub_policies: int = 1,
    ) -> None:
        super().__init__()
        self.n_agents, self.act_dim, self.share_parameters = n_agents, act_dim, share_parameters
        id_dim = n_agents if share_parameters else 0
        members = n_sub_policies * (1 if share_parameters else n_agents)
        self.mu = BatchedMLP(members, feature_dim + id_dim, net_arch, act_dim, activation_fn)
        self.register_buffer("agent_ids", th.eye(n_agents), persistent=False)
        load_layers_saved_unnested(self, "mu")

    def member_inputs(self, features: th.Tensor) -> th.Tensor:
        """``(B, N, F)`` to the rows each member reads: ``(N, B, F)``, or with shared parameters
        ``(1, N * B, F + N)`` (every agent's rows, with their ids)."""
        inputs = features.transpose(0, 1)
        if self.share_parameters:
            inputs = with_agent_ids(inputs, self.agent_ids).flatten(0, 1).unsqueeze(0)
        return inputs

    def forward(self, features: th.Tensor, sub_policies: th.Tensor | None = None) -> th.Tensor:
        """Every agent's pre-activation output.

        :param features: ``(B, N, F)``
        :param sub_policies: ensembles only (``None`` here)
        :return: ``(N, B, A)``
        """
        return self.mu(self.member_inputs(features)).view(self.n_agents, features.shape[0], self.act_dim)

    def sub_policies_to_act(self, indices: th.Tensor | None, n_rows: int) -> th.Tensor | None:
        """The sub-policies action selection uses: none without an ensemble."""
        return None


class CentralisedCritic(nn.Module):
    """Every agent's centralised critic ``Q_i(x, a_1, ..., a_N)`` (MADDPG), batched.

    ``x`` is every agent's features (the paper) or the env's global state; member ``k * N + i`` is
    critic ``k`` of agent ``i``. :meth:`forward` takes the context of :meth:`context`, so the
    actor update and the critic update, which share it, build it once.

    :param n_agents: N
    :param feature_dim: F, each agent's feature size
    :param act_dim: A
    :param net_arch: hidden sizes
    :param n_critics: critics per agent (2: TD3's clipped double-Q)
    :param activation_fn: activation between hidden layers
    :param state_dim: the env's global state size when the critic reads the state instead of the features
    :param share_parameters: one network per critic index for all agents, fed a one-hot agent id
    :param branch_size: separate state and action branches of this width (the rover domain's critic,
        :class:`~sb3_maddpg.common.batched.BranchedCritic`); ``None``: one MLP
    :param team: one critic (per critic index) for the whole team, ``Q(x, a_1, ..., a_N)`` of the
        reward every agent shares, instead of N critics that would all learn that same function;
        each actor still follows it with only its own action replaced. Its Q-values have one row
        (:attr:`n_value_rows`) instead of N
    :param alive_flags: the context also holds each agent's alive flag (agents that finish early;
        a centralised critic only: a local critic sees its own agent, whose finished rows are masked)
    """

    #: Whether each critic sees every agent (else only its own).
    centralised = True

    def __init__(
        self,
        n_agents: int,
        feature_dim: int,
        act_dim: int,
        net_arch: list[int],
        n_critics: int = 1,
        activation_fn: type[nn.Module] = nn.ReLU,
        state_dim: int | None = None,
        share_parameters: bool = False,
        branch_size: int | None = None,
        team: bool = False,
        alive_flags: bool = False,
    ) -> None:
        super().__init__()
        if team and (branch_size is not None or not self.centralised):
            raise ValueError(
                "team=True is one centralised MLP critic for the team: it takes neither branch_size nor "
                f"{type(self).__name__}'s local inputs."
            )
        self.n_agents, self.act_dim, self.n_critics, self.team = n_agents, act_dim, n_critics, team
        self.share_parameters, self.state_dim = share_parameters and not team, state_dim
        #: The rows of Q-values and of their targets: one per agent, or the team's one.
        self.n_value_rows = 1 if team else n_agents
        id_dim = n_agents if self.share_parameters else 0
        self.alive_flags = alive_flags and self.centralised
        flag_dim = n_agents if self.alive_flags else 0
        context_dim, action_dim = self.input_dims(feature_dim) + flag_dim + id_dim, self.action_dim()
        members = n_critics * (1 if self.share_parameters else self.n_value_rows)
        if branch_size is None:
            self.qf: nn.Module = BatchedMLP(members, context_dim + action_dim, net_arch, 1, activation_fn)
        else:
            self.qf = BranchedCritic(members, context_dim, action_dim, branch_size, net_arch, activation_fn)
        #: A plain MLP per agent: its first layer can take the context and the actions apart (see forward).
        self.split_first_layer = branch_size is None and not self.share_parameters
        # Where agent i's action enters the first layer of critic k's member: k * N + i, or k for a team critic.
        own_rows = (context_dim + self.own_slots() + th.arange(act_dim)).repeat(n_critics, 1)
        own_members = th.arange(n_critics).repeat_interleave(n_agents) if team else th.arange(members)
        self.register_buffer("own_action_rows", own_rows, persistent=False)
        self.register_buffer("member_index", own_members[:, None], persistent=False)
        self.register_buffer("agent_ids", th.eye(n_agents), persistent=False)
        load_layers_saved_unnested(self, "qf")

    # -- the layout of the inputs (LocalCritic overrides these) --------------------------------
    def input_dims(self, feature_dim: int) -> int:
        """The context size: the state, or every agent's features."""
        return self.state_dim if self.state_dim is not None else self.n_agents * feature_dim

    def action_dim(self) -> int:
        return self.n_agents * self.act_dim

    def own_slots(self) -> th.Tensor:
        """``(N, 1)``: where agent ``i``'s action starts in critic ``i``'s action input."""
        return th.arange(self.n_agents)[:, None] * self.act_dim

    def context(self, features: th.Tensor, states: th.Tensor | None, alive: th.Tensor | None = None) -> th.Tensor:
        """What each critic sees besides the actions.

        :param features: ``(B, N, F)``
        :param states: ``(B, state_dim)`` when the critic reads the state, else ignored
        :param alive: ``(B, N)``, 1 for the agents in the episode: a finished agent's features are zeros
            (and, with ``alive_flags``, its flag 0); ``None``: every agent is in it
        :return: ``(N, B, context_dim)``, the same rows for every agent (ids aside); a team critic's
            ``(1, B, context_dim)``
        """
        if alive is not None:
            features = features * alive.unsqueeze(-1)
        context = states if self.state_dim is not None else features.flatten(1)
        if self.alive_flags:
            context = th.cat([context, features.new_ones(features.shape[:2]) if alive is None else alive], dim=-1)
        context = context.unsqueeze(0).expand(self.n_value_rows, -1, -1)
        return with_agent_ids(context, self.agent_ids) if self.share_parameters else context

    def joint_actions(self, actions: th.Tensor, own_actions: th.Tensor | None) -> th.Tensor:
        """The action part of each critic's input, ``(N, B, N * A)`` (a team critic's: ``(1, B, N * A)``).

        :param actions: ``(B, N, A)``, or ``(N, B, N, A)``: a joint action per critic
        :param own_actions: ``(N, B, A)``: agent ``i``'s slot of critic ``i`` takes ``own_actions[i]``
        """
        if actions.dim() == 4:
            return actions.flatten(2)
        if own_actions is None:
            return actions.flatten(1).unsqueeze(0).expand(self.n_value_rows, -1, -1)
        own_slot = th.eye(self.n_agents, dtype=th.bool, device=actions.device).view(self.n_agents, 1, -1, 1)
        return th.where(own_slot, own_actions.transpose(0, 1).unsqueeze(0), actions.unsqueeze(0)).flatten(2)

    # -- Q-values -------------------------------------------------------------------------------
    def forward(self, context: th.Tensor, actions: th.Tensor, own_actions: th.Tensor | None = None) -> th.Tensor:
        """Every critic's Q-value.

        :param context: ``(N, B, context_dim)`` from :meth:`context`
        :param actions: the joint action ``(B, N, A)`` every critic sees, or ``(N, B, N, A)`` a joint
            action per critic (inferred policies: each critic's own models of the other agents)
        :param own_actions: ``(N, B, A)``, the actor update's ``a_i = mu_i(o_i)``: when given, critic
            ``i`` sees it in agent ``i``'s slot instead, the result is differentiable in
            ``own_actions`` only, and no critic weight receives a gradient
        :return: ``(n_critics, N, B)``; a team critic's ``(n_critics, 1, B)`` without ``own_actions``
            (with them, row ``i`` is the team critic at agent ``i``'s own action)
        """
        if own_actions is None:
            return self._q_values(context, self.joint_actions(actions, None))
        if self.split_first_layer and actions.dim() == 3:
            return self._q_values_own_slot(context, actions, own_actions, self.n_critics)
        self.requires_grad_(False)
        try:
            return self._q_values(context, self.joint_actions(actions, own_actions))
        finally:
            self.requires_grad_(True)

    def q1_forward(self, context: th.Tensor, actions: th.Tensor, own_actions: th.Tensor) -> th.Tensor:
        """Each agent's first critic at its own action ``own_actions[i]``: the actor update's Q-values.

        As SB3's ``ContinuousCritic.q1_forward`` (TD3's actor loss reads only the first critic), the
        other critics are not evaluated. Arguments as :meth:`forward` with ``own_actions``.

        :return: ``(N, B)``
        """
        if self.split_first_layer and actions.dim() == 3:
            return self._q_values_own_slot(context, actions, own_actions, 1)[0]
        return self(context, actions, own_actions=own_actions)[0]

    def value_rows(self, per_agent: th.Tensor) -> th.Tensor:
        """Each agent's rewards or dones ``(N, B)`` as the rows of the Q-values: themselves, or for a
        team critic the team's one row, which every agent must share.

        :raises ValueError: a team critic's agents with different rewards (or dones) in the batch
        """
        if not self.team:
            return per_agent
        differs = (per_agent != per_agent[:1]).any(dim=1)
        if bool(differs.any()):
            agent = int(differs.nonzero()[0, 0])
            raise ValueError(
                f"team_critic=True learns one return for the team, but agent {agent}'s rewards or terminations "
                "differ from agent 0's in the replay buffer: the task does not give every agent the same "
                "reward. Use team_critic=False (a critic per agent, the paper's MADDPG)."
            )
        return per_agent[:1]

    def _q_values(self, context: th.Tensor, critic_actions: th.Tensor) -> th.Tensor:
        n_rows = (self.n_critics, self.n_value_rows, -1)
        if self.split_first_layer:
            first = self.qf[0]
            hidden = _first_layer(self._per_critic(context), self._per_critic(critic_actions), first.weight, first.bias)
            return _rest_of_mlp(self.qf, hidden).view(n_rows)
        inputs = th.cat([context, critic_actions], dim=-1)
        if self.share_parameters:  # each shared critic reads every agent's rows (with its id in the context)
            return self.qf(inputs.flatten(0, 1).unsqueeze(0).expand(self.n_critics, -1, -1)).view(n_rows)
        return self.qf(self._per_critic(inputs)).view(n_rows)

    def _q_values_own_slot(
        self, context: th.Tensor, actions: th.Tensor, own_actions: th.Tensor, n_critics: int
    ) -> th.Tensor:
        """The actor update's Q-values of each agent's first ``n_critics`` critics, with the first layer
        split at the own slot.

        The pre-activation at the buffer's joint action needs no gradient; the own slot's change,
        ``(mu_i(o_i) - a_i) W_i,own``, carries it. The backward pass then reads only the own slot's
        rows of the first layer instead of the whole centralised input, and skips every critic
        weight gradient: the part of the update that grows with N. A team critic's pre-activation at
        the buffer's action is one row per critic, which each agent's own change is added to.
        """
        members = n_critics * self.n_value_rows  # critic k of agent i is member k * N + i: the first ones
        first = self.qf[0]
        weight, bias = first.weight.detach()[:members], first.bias.detach()[:members]
        with th.no_grad():
            critic_actions = self._per_critic(self.joint_actions(actions, None), n_critics)
            hidden = _first_layer(self._per_critic(context, n_critics), critic_actions, weight, bias)
        rows = n_critics * self.n_agents
        own_weight = weight[self.member_index[:rows], self.own_action_rows[:rows]]  # (n_critics * N, A, H)
        own_change = self._per_critic(own_actions - actions.transpose(0, 1), n_critics)
        change = th.bmm(own_change, own_weight)
        if self.team:  # each critic's one row, moved by each agent's own change: (n_critics, N * B, H)
            hidden = (hidden.unsqueeze(1) + change.view(n_critics, self.n_agents, *change.shape[1:])).flatten(1, 2)
        else:
            hidden = hidden + change
        return _rest_of_mlp(self.qf, hidden, detach=True, members=members).view(n_critics, self.n_agents, -1)

    def _per_critic(self, rows: th.Tensor, n_critics: int | None = None) -> th.Tensor:
        """``(N, ...)`` inputs of the N agents' critics to ``(n_critics * N, ...)``, one copy per critic.

        :param n_critics: the copies; ``None``: every critic
        """
        n_critics = self.n_critics if n_critics is None else n_critics
        if n_critics == 1:
            return rows
        return rows.unsqueeze(0).expand(n_critics, *rows.shape).reshape(-1, *rows.shape[1:])


class LocalCritic(CentralisedCritic):
    """Every agent's local critic ``Q_i(o_i, a_i)`` (IDDPG: no information about the other agents).

    The parameters are :class:`CentralisedCritic`'s (``state_dim`` is never given: the state is global).
    """

    centralised = False

    def input_dims(self, feature_dim: int) -> int:
        return feature_dim

    def action_dim(self) -> int:
        return self.act_dim

    def own_slots(self) -> th.Tensor:
        return th.zeros(self.n_agents, 1, dtype=th.long)

    def context(self, features: th.Tensor, states: th.Tensor | None, alive: th.Tensor | None = None) -> th.Tensor:
        """:param features: ``(B, N, F)``
        :param alive: ignored: each critic sees its own agent, whose finished rows are left out of its loss
        :return: ``(N, B, F)``: agent ``i``'s own features (with its id when shared)"""
        context = features.transpose(0, 1)
        return with_agent_ids(context, self.agent_ids) if self.share_parameters else context

    def joint_actions(self, actions: th.Tensor, own_actions: th.Tensor | None) -> th.Tensor:
        """``(N, B, A)``: agent ``i``'s own action (``own_actions[i]`` when given)."""
        return actions.transpose(0, 1) if own_actions is None else own_actions


def _first_layer(context: th.Tensor, critic_actions: th.Tensor, weight: th.Tensor, bias: th.Tensor) -> th.Tensor:
    """A critic's first layer on ``[context, actions]`` without building that concatenation.

    A centralised critic's context is every agent's observation, the same rows for all N
    critics; concatenating it with the actions would copy it N times.
    """
    context_dim = context.shape[-1]
    hidden = th.baddbmm(bias, context, weight[:, :context_dim])
    return hidden.baddbmm_(critic_actions, weight[:, context_dim:])  # in place: no copy of the (N, B, H) sum


def _rest_of_mlp(mlp: BatchedMLP, hidden: th.Tensor, detach: bool = False, members: int | None = None) -> th.Tensor:
    """The layers after the first, on the first layer's pre-activation; ``(members, B)``.

    :param detach: use the weights without recording their gradients (the actor update's pass)
    :param members: with ``detach``, only the first ``members`` networks (``hidden`` holds their rows)
    """
    layers: list[Callable[[th.Tensor], th.Tensor]] = list(mlp)[1:]
    for module in layers:
        if isinstance(module, BatchedLinear) and detach:
            hidden = th.baddbmm(module.bias.detach()[:members], hidden, module.weight.detach()[:members])
        else:
            hidden = module(hidden)
    return hidden.squeeze(-1)
