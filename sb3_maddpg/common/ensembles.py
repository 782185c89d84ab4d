"""Policy ensembles (Lowe et al., 2017, section 4.3): K sub-policies per agent.

At the start of every episode each agent draws one of its K sub-policies and acts with it to
the end of the episode. The replay buffer stores the drawn index with every transition, so the
transitions of sub-policy ``k`` of agent ``i`` are that sub-policy's own replay data; the actor
objective of agent ``i`` is the mean over its K sub-policies of each one's objective on its own
transitions. The K x N actors are one batched network of ``K * N`` members (member
``k * N + i`` is sub-policy ``k`` of agent ``i``), so all of them run in one pass.

:class:`EnsembleActor` is the policy's actor then; the helpers are pure functions on index arrays
and tensors, and the algorithm decides when to draw (episode starts).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch as th
import torch.nn.functional as F

from sb3_maddpg.common.policies import BatchedActor


def team_index(teams: Sequence[str]) -> np.ndarray:
    """Each agent's team as an integer, in order of first appearance (``("a", "b", "a")`` -> ``[0, 1, 0]``)."""
    order = list(dict.fromkeys(teams))
    return np.asarray([order.index(team) for team in teams], dtype=np.int64)


def draw_sub_policies(
    n_rows: int,
    n_sub_policies: int,
    n_agents: int,
    teams: np.ndarray | None = None,
) -> np.ndarray:
    """Draw a sub-policy per agent (per team when ``teams`` is given) for ``n_rows`` envs.

    NumPy's global generator is used, as SB3's replay buffers do, so the algorithm's ``seed``
    makes the draws reproducible.

    :param n_rows: how many envs (rows) to draw for
    :param n_sub_policies: K
    :param n_agents: N
    :param teams: ``(N,)`` integer team of each agent (:func:`team_index`): agents of one team
        share the drawn index; ``None`` draws independently per agent
    :return: ``(n_rows, N)`` int64 indices in ``[0, K)``
    """
    if teams is None:
        return np.random.randint(0, n_sub_policies, size=(n_rows, n_agents)).astype(np.int64)  # noqa: NPY002
    per_team = np.random.randint(0, n_sub_policies, size=(n_rows, int(teams.max()) + 1))  # noqa: NPY002
    return per_team[:, teams].astype(np.int64)


def as_sub_policy_indices(indices: int | Sequence[int] | np.ndarray, n_agents: int, n_sub_policies: int) -> np.ndarray:
    """Validate user indices: an int (every agent), ``(N,)`` (per agent) or ``(rows, N)``.

    :return: ``(rows, N)`` int64, ``rows = 1`` for the broadcast forms
    """
    array = np.asarray(indices)
    if not np.issubdtype(array.dtype, np.integer):
        raise ValueError(f"Sub-policy indices must be integers, got {array.dtype} ({indices!r}).")
    if array.ndim == 0:
        array = np.full((1, n_agents), int(array))
    elif array.ndim == 1:
        array = array[None]
    if array.ndim != 2 or array.shape[1] != n_agents:
        raise ValueError(
            f"Sub-policy indices must be an int, one per agent ({n_agents},) or (n_rows, {n_agents}); "
            f"got shape {np.shape(indices)}."
        )
    if array.min() < 0 or array.max() >= n_sub_policies:
        raise ValueError(f"Sub-policy indices must be in [0, {n_sub_policies}), got {array.tolist()}.")
    return array.astype(np.int64)


def select_sub_policies(outputs: th.Tensor, indices: th.Tensor) -> th.Tensor:
    """Pick each agent's acting sub-policy for every row.

    :param outputs: ``(K, N, B, D)`` every sub-policy's output
    :param indices: ``(B, N)`` (or ``(1, N)``, broadcast) the sub-policy of each agent per row
    :return: ``(N, B, D)``
    """
    _, n_agents, batch, dim = outputs.shape
    index = indices.T.expand(n_agents, batch)[None, :, :, None].expand(1, n_agents, batch, dim)
    return outputs.gather(0, index)[0]


def sub_policy_mean(values: th.Tensor, indices: th.Tensor | None, n_sub_policies: int) -> th.Tensor:
    """Each agent's mean over its sub-policies of the per-sub-policy mean over its own rows.

    Without ensembles (``indices is None``) it is the plain mean over the batch. Sub-policies
    with no row in this batch are left out of the mean (they get no gradient this step).

    :param values: ``(N, B)`` per-agent, per-row values (e.g. the actor loss terms)
    :param indices: ``(B, N)`` the sub-policy each agent acted with in each row
    :param n_sub_policies: K
    :return: ``(N,)``
    """
    if indices is None:
        return values.mean(dim=1)
    one_hot = F.one_hot(indices.T, n_sub_policies).to(values.dtype)  # (N, B, K)
    counts = one_hot.sum(dim=1)  # (N, K)
    sums = th.einsum("nb,nbk->nk", values, one_hot)
    present = (counts > 0).to(values.dtype)
    return (sums / counts.clamp(min=1.0) * present).sum(dim=1) / present.sum(dim=1)


class EnsembleActor(BatchedActor):
    """K sub-policies per agent, one batched network of ``K * N`` members (member ``k * N + i`` is
    sub-policy ``k`` of agent ``i``; with shared parameters, member ``k`` serves every agent).

    The parameters are :class:`~sb3_maddpg.common.policies.BatchedActor`'s, with ``n_sub_policies`` K.
    """

    def __init__(self, *args, n_sub_policies: int, **kwargs) -> None:
        super().__init__(*args, n_sub_policies=n_sub_policies, **kwargs)
        self.n_sub_policies = n_sub_policies

    def forward(self, features: th.Tensor, sub_policies: th.Tensor | None = None) -> th.Tensor:
        """Every sub-policy runs in the batched pass; each row keeps its own agents' outputs.

        :param features: ``(B, N, F)``
        :param sub_policies: ``(B, N)`` (or ``(1, N)``) the sub-policy each agent acts with in each row
        :return: ``(N, B, A)``
        """
        if sub_policies is None:
            raise ValueError("An ensemble's actor outputs need the sub-policy of each agent (sub_policies).")
        inputs = self.member_inputs(features).repeat(self.n_sub_policies, 1, 1)
        outputs = self.mu(inputs).reshape(self.n_sub_policies, self.n_agents, features.shape[0], self.act_dim)
        return select_sub_policies(outputs, sub_policies)

    def sub_policies_to_act(self, indices: th.Tensor | None, n_rows: int) -> th.Tensor:
        """The sub-policies action selection uses: ``indices`` (the algorithm's choice), or a fresh draw
        per row and agent when ``None``."""
        if indices is None:
            return th.randint(self.n_sub_policies, (n_rows, self.n_agents), device=self.agent_ids.device)
        if indices.shape[0] not in (1, n_rows):
            raise ValueError(
                f"{indices.shape[0]} rows of sub-policy indices for {n_rows} observations: "
                "set one row per observation, or a single row for all."
            )
        return indices
