"""The losses of agents that finish early: their rows after their own end are left out.

:class:`~sb3_maddpg.envs.JointEnv` marks in ``info["agent_alive"]`` which agents took part in each
step, and :class:`~sb3_maddpg.MultiAgentReplayBuffer` keeps it (``agent_alive``). In an update, agent
``i``'s transition ``t`` counts when ``alive[t, i]``: its own last transition does (with its
termination, so its value is not bootstrapped past its end), the later ones do not. The critics see
a finished agent as zeros (its observation and its action), plus its alive flag when the agents' spec
asks for it (``alive_flags``); in the next state an agent is alive when it was alive and did not
terminate (a truncated agent's value is bootstrapped from its last observation).

Without a finished agent in the buffer (``agent_alive`` is ``None``) nothing here runs, so the update is
the same, bit for bit, as before.
"""

from __future__ import annotations

import torch as th


def alive_after(alive: th.Tensor, agent_dones: th.Tensor) -> th.Tensor:
    """``(B, N)``: the agents in the episode after the step: alive in it, and not terminated there."""
    return alive * (1.0 - agent_dones)


def mask_actions(actions: th.Tensor, alive: th.Tensor | None) -> th.Tensor:
    """``(B, N, A)`` joint actions with a finished agent's action zeros (the env ignores it)."""
    return actions if alive is None else actions * alive.unsqueeze(-1)


def value_row_weights(alive: th.Tensor, n_value_rows: int) -> th.Tensor:
    """``(rows, B)``: which rows count in each value row's loss; a team critic's row counts while any agent plays."""
    rows = alive.T
    return rows if n_value_rows == rows.shape[0] else rows.amax(dim=0, keepdim=True)


def masked_mean(losses: th.Tensor, weights: th.Tensor | None) -> th.Tensor:
    """The mean over the last axis (the batch) of the rows that count.

    :param losses: ``(..., rows, B)``
    :param weights: ``(rows, B)`` 1 where a row counts; ``None``: a plain mean
    """
    if weights is None:
        return losses.mean(dim=-1)
    return (losses * weights).sum(dim=-1) / weights.sum(dim=-1).clamp(min=1.0)


def as_mean_weights(weights: th.Tensor | None) -> th.Tensor | None:
    """``(rows, B)`` weights whose plain mean over ``B`` is the mean over the rows that count."""
    if weights is None:
        return None
    return weights * (weights.shape[-1] / weights.sum(dim=-1, keepdim=True).clamp(min=1.0))
