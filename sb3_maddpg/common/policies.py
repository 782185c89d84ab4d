"""The networks of every agent, batched: actors and critics as modules with a ``forward``.

As in SB3's ``common/policies.py`` (``ContinuousCritic``) and ``td3/policies.py`` (``Actor``), each
network is an ``nn.Module`` the policy builds in ``make_actor`` / ``make_critic``. Here one module holds
every agent's network (see :mod:`~sb3_maddpg.common.batched`), so a forward pass serves all agents:

- :class:`BatchedActor`: the actors ``mu_i(o_i)``, member ``i`` for agent ``i``;
- :class:`CentralisedCritic`: MADDPG's critics ``Q_i(x, a_1, ..., a_N)``, member ``k * N + i`` for
  critic ``k`` of agent ``i`` (``n_critics > 1``: twin critics, as TD3 and MATD3);
- :class:`LocalCritic`: IDDPG's critics ``Q_i(o_i, a_i)``, a sibling of the centralised one (both
  are :class:`BaseCritic`, which holds the Q-networks and the actor update's pass).

With ``share_parameters`` one member serves every agent, told apart by a one-hot agent id appended
to its inputs. Shapes: ``B`` rows, ``N`` agents, ``F`` features per agent, ``A`` the largest action size.
"""

from __future__ import annotations

from typing import Any

import torch as th
from torch import nn

from sb3_maddpg.common.batched import BatchedMLP, BranchedCritic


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


class BaseCritic(nn.Module):
    """``n_critics`` Q-networks per value row over ``[context, actions]``, batched (SB3's ``ContinuousCritic``).

    The base of :class:`CentralisedCritic` and :class:`LocalCritic`, which define what each critic
    sees (:meth:`context`, :meth:`joint_actions`, :meth:`own_joint_actions`). Member ``k * R + r`` is
    critic ``k`` of value row ``r`` (``R``: :attr:`n_value_rows`, the agents or a team's one row).
    The parameters not listed are :class:`CentralisedCritic`'s.

    :param context_dim: the size of each critic's context (agent ids included)
    :param action_dim: the size of each critic's action input
    :param own_slots: ``(N, 1)``, where agent ``i``'s action starts in the action input of the critic
        its actor follows
    :param n_value_rows: the rows of Q-values: N, or a team critic's 1
    """

    def __init__(
        self,
        n_agents: int,
        act_dim: int,
        context_dim: int,
        action_dim: int,
        own_slots: th.Tensor,
        net_arch: list[int],
        n_critics: int,
        activation_fn: type[nn.Module],
        share_parameters: bool,
        branch_size: int | None,
        n_value_rows: int,
    ) -> None:
        super().__init__()
        self.n_agents, self.act_dim, self.n_critics = n_agents, act_dim, n_critics
        self.share_parameters, self.n_value_rows = share_parameters, n_value_rows
        members = n_critics * (1 if share_parameters else n_value_rows)
        if branch_size is None:
            self.qf: nn.Module = BatchedMLP(members, context_dim + action_dim, net_arch, 1, activation_fn)
        else:
            self.qf = BranchedCritic(members, context_dim, action_dim, branch_size, net_arch, activation_fn)
        #: A plain MLP per value row: its first layer takes the context and the actions apart (see
        #: :meth:`~sb3_maddpg.common.batched.BatchedMLP.forward_split`), and the actor update's pass
        #: re-evaluates only the own action's slot.
        self.split_first_layer = branch_size is None and not share_parameters
        # The first-layer input columns of agent i's action in critic k's member, at k * N + i.
        own_columns = (context_dim + own_slots + th.arange(act_dim)).repeat(n_critics, 1)
        self.register_buffer("own_action_columns", own_columns, persistent=False)
        self.register_buffer("agent_ids", th.eye(n_agents), persistent=False)
        load_layers_saved_unnested(self, "qf")

    def joint_actions(self, actions: th.Tensor) -> th.Tensor:
        """The action input of each value row's critics, ``(R, B, action_dim)``, from the joint action ``(B, N, A)``."""
        raise NotImplementedError

    def own_joint_actions(self, actions: th.Tensor, own_actions: th.Tensor) -> th.Tensor:
        """``(N, B, action_dim)``: agent ``i``'s critic's action input, ``own_actions[i]`` in agent ``i``'s slot."""
        raise NotImplementedError

    def forward(self, context: th.Tensor, actions: th.Tensor, own_actions: th.Tensor | None = None) -> th.Tensor:
        """Every critic's Q-value at the joint action, or, for the actor update, at each agent's own action.

        :param context: ``(R, B, context_dim)`` from :meth:`context`
        :param actions: ``(B, N, A)``, the joint action every critic sees
        :param own_actions: ``(N, B, A)``, the actor update's ``a_i = mu_i(o_i)``: when given, agent ``i``'s
            critic sees it in agent ``i``'s slot instead, the result is differentiable in ``own_actions``
            only, and no critic weight records a gradient
        :return: ``(n_critics, R, B)``; with ``own_actions`` ``(n_critics, N, B)`` (for a team critic, row
            ``i`` is the team critic at agent ``i``'s own action)
        """
        if own_actions is None:
            return self._q_values(context, self.joint_actions(actions))
        return self._q_values_at_own_actions(context, actions, own_actions, self.n_critics)

    def q1_forward(self, context: th.Tensor, actions: th.Tensor, own_actions: th.Tensor) -> th.Tensor:
        """Each agent's first critic at its own action ``own_actions[i]``: the actor update's Q-values.

        As SB3's ``ContinuousCritic.q1_forward`` (TD3's actor loss reads only the first critic), the
        other critics are not evaluated where the first layer is split. Arguments as :meth:`forward`
        with ``own_actions``.

        :return: ``(N, B)``
        """
        return self._q_values_at_own_actions(context, actions, own_actions, 1)[0]

    def value_rows(self, per_agent: th.Tensor) -> th.Tensor:
        """Each agent's rewards or dones ``(N, B)`` as the rows of the Q-values (here: themselves)."""
        return per_agent

    def _q_values(self, context: th.Tensor, critic_actions: th.Tensor, frozen: bool = False) -> th.Tensor:
        """``(n_critics, R, B)`` from each value row's context and action input (``(R, B, ...)`` each).

        :param frozen: evaluate the networks with their weights detached (no weight records a gradient)
        """
        n_rows = (self.n_critics, self.n_value_rows, -1)
        if self.split_first_layer:
            return self.qf.forward_split(self._per_critic(context), self._per_critic(critic_actions)).view(n_rows)
        inputs = th.cat([context, critic_actions], dim=-1)
        if self.share_parameters:  # each shared critic reads every agent's rows (with its id in the context)
            inputs = inputs.flatten(0, 1).unsqueeze(0).expand(self.n_critics, -1, -1)
        else:
            inputs = self._per_critic(inputs)
        return (self.qf.forward_frozen(inputs) if frozen else self.qf(inputs)).view(n_rows)

    def _q_values_at_own_actions(
        self, context: th.Tensor, actions: th.Tensor, own_actions: th.Tensor, n_critics: int
    ) -> th.Tensor:
        """The actor update's Q-values, ``(n_critics, N, B)``: every critic (the plain MLP: the first
        ``n_critics``) at each agent's own action, with frozen weights.

        With a plain MLP per value row, the pre-activation at the buffer's joint action needs no
        gradient; the own slot's change, ``(mu_i(o_i) - a_i) W_i,own``, carries it (see
        :meth:`~sb3_maddpg.common.batched.BatchedMLP.forward_frozen_with_input_change`): the part of
        the update that grows with N. A team critic's one row per critic takes each agent's change.
        """
        if not self.split_first_layer:
            return self._q_values(context, self.own_joint_actions(actions, own_actions), frozen=True)
        own_change = self._per_critic(own_actions - actions.transpose(0, 1), n_critics)
        q = self.qf.forward_frozen_with_input_change(
            self._per_critic(context, n_critics),
            self._per_critic(self.joint_actions(actions), n_critics),
            own_change,
            self.own_action_columns[: n_critics * self.n_agents],
        )
        return q.view(n_critics, self.n_agents, -1)

    def _per_critic(self, rows: th.Tensor, n_critics: int | None = None) -> th.Tensor:
        """``(R, ...)`` inputs of the value rows' critics to ``(n_critics * R, ...)``, one copy per critic.

        :param n_critics: the copies; ``None``: every critic
        """
        n_critics = self.n_critics if n_critics is None else n_critics
        if n_critics == 1:
            return rows
        return rows.unsqueeze(0).expand(n_critics, *rows.shape).reshape(-1, *rows.shape[1:])


class CentralisedCritic(BaseCritic):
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
    :param team: one MLP critic (per critic index, so ``branch_size`` is ``None``; the policy checks
        it) for the whole team, ``Q(x, a_1, ..., a_N)`` of the reward every agent shares, instead of N
        critics that would all learn that same function; each actor still follows it with only its
        own action replaced. Its Q-values have one row (:attr:`n_value_rows`) instead of N
    :param alive_flags: the context also holds each agent's alive flag (agents that finish early)
    """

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
        share_parameters = share_parameters and not team  # the team's critic needs no agent id
        observed_dim = state_dim if state_dim is not None else n_agents * feature_dim
        context_dim = observed_dim + (n_agents if alive_flags else 0) + (n_agents if share_parameters else 0)
        super().__init__(
            n_agents,
            act_dim,
            context_dim,
            n_agents * act_dim,
            own_slots=th.arange(n_agents)[:, None] * act_dim,
            net_arch=net_arch,
            n_critics=n_critics,
            activation_fn=activation_fn,
            share_parameters=share_parameters,
            branch_size=branch_size,
            n_value_rows=1 if team else n_agents,
        )
        self.state_dim, self.team, self.alive_flags = state_dim, team, alive_flags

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

    def joint_actions(self, actions: th.Tensor) -> th.Tensor:
        """``(R, B, N * A)``: the joint action ``(B, N, A)``, the same for every critic."""
        return actions.flatten(1).unsqueeze(0).expand(self.n_value_rows, -1, -1)

    def own_joint_actions(self, actions: th.Tensor, own_actions: th.Tensor) -> th.Tensor:
        """``(N, B, N * A)``: the joint action with agent ``i``'s slot of critic ``i`` taking ``own_actions[i]``."""
        own_slot = th.eye(self.n_agents, dtype=th.bool, device=actions.device).view(self.n_agents, 1, -1, 1)
        return th.where(own_slot, own_actions.transpose(0, 1).unsqueeze(0), actions.unsqueeze(0)).flatten(2)

    def forward_per_critic_actions(self, context: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """Every critic's Q-value at a joint action of its own (inferred policies: each critic's target
        reads its agent's models of the others).

        :param context: ``(N, B, context_dim)`` from :meth:`context`
        :param actions: ``(N, B, N, A)``, critic ``i``'s joint action at ``actions[i]``
        :return: ``(n_critics, N, B)``
        """
        return self._q_values(context, actions.flatten(2))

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


class LocalCritic(BaseCritic):
    """Every agent's local critic ``Q_i(o_i, a_i)`` (IDDPG: no information about the other agents).

    Member ``k * N + i`` is critic ``k`` of agent ``i``. The parameters are :class:`CentralisedCritic`'s
    but for ``state_dim`` (the state is global), ``team`` and ``alive_flags`` (a finished agent's rows
    are left out of its critic's loss).
    """

    def __init__(
        self,
        n_agents: int,
        feature_dim: int,
        act_dim: int,
        net_arch: list[int],
        n_critics: int = 1,
        activation_fn: type[nn.Module] = nn.ReLU,
        share_parameters: bool = False,
        branch_size: int | None = None,
    ) -> None:
        super().__init__(
            n_agents,
            act_dim,
            feature_dim + (n_agents if share_parameters else 0),
            act_dim,
            own_slots=th.zeros(n_agents, 1, dtype=th.long),
            net_arch=net_arch,
            n_critics=n_critics,
            activation_fn=activation_fn,
            share_parameters=share_parameters,
            branch_size=branch_size,
            n_value_rows=n_agents,
        )

    def context(
        self, features: th.Tensor, states: th.Tensor | None = None, alive: th.Tensor | None = None
    ) -> th.Tensor:
        """:param features: ``(B, N, F)``
        :param states: ignored: the state is global
        :param alive: ignored: each critic sees its own agent, whose finished rows are left out of its loss
        :return: ``(N, B, F)``: agent ``i``'s own features (with its id when shared)"""
        context = features.transpose(0, 1)
        return with_agent_ids(context, self.agent_ids) if self.share_parameters else context

    def joint_actions(self, actions: th.Tensor) -> th.Tensor:
        return actions.transpose(0, 1)  # (N, B, A): agent i's own action

    def own_joint_actions(self, actions: th.Tensor, own_actions: th.Tensor) -> th.Tensor:
        """``(N, B, A)``: ``own_actions`` (a local critic sees only its agent's action)."""
        return own_actions
