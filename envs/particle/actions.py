"""mpe2's action encoding, vectorised over agents.

A movable agent's movement action has 5 parts: no-op, left, right, down, up.

- continuous: ``Box(0, 1, (5 + dim_c,))``; the force is ``[a2 - a1, a4 - a3] * sensitivity``
  (``a0`` is ignored), the message ``a[5:]`` is copied raw;
- discrete: ``Discrete(5)`` (times ``dim_c`` for agents that speak); index ``k % 5`` moves by
  ``MOVES[k % 5] * sensitivity`` and ``k // 5`` is the one-hot message.

``sensitivity`` is the agent's ``accel`` in mpe2, 5.0 when unset.
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

#: Size of the movement part of an action.
MOVE_DIM = 5
#: mpe2's default force multiplier (an agent's ``accel`` when it is ``None``).
DEFAULT_SENSITIVITY = 5.0
#: Unit force of each discrete movement action: no-op, left, right, down, up.
MOVES = np.array([[0.0, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])


def movement_action_space(continuous: bool, dim_c: int = 0) -> spaces.Space:
    """mpe2's action space of a movable agent that speaks on a ``dim_c`` channel (``dim_c=0``: silent)."""
    if continuous:
        return spaces.Box(low=0.0, high=1.0, shape=(MOVE_DIM + dim_c,), dtype=np.float32)
    return spaces.Discrete(MOVE_DIM * max(dim_c, 1))


def continuous_to_force(actions: np.ndarray, sensitivity: float | np.ndarray = DEFAULT_SENSITIVITY) -> np.ndarray:
    """Movement forces from continuous actions.

    :param actions: ``(n_agents, >= 5)`` values in ``[0, 1]``
    :param sensitivity: a scalar or one per agent
    :return: ``(n_agents, 2)`` float64 forces
    """
    actions = np.asarray(actions)
    if actions.ndim != 2 or actions.shape[1] < MOVE_DIM:
        raise ValueError(f"Expected continuous actions of shape (n_agents, >= {MOVE_DIM}), got {actions.shape}.")
    # Subtract in the actions' own dtype (float32 from the Box), as mpe2 does, then widen.
    u = (actions[:, 2:5:2] - actions[:, 1:4:2]).astype(np.float64)  # [a2 - a1, a4 - a3]
    return u * _per_agent(sensitivity)


def discrete_to_force(actions: np.ndarray, sensitivity: float | np.ndarray = DEFAULT_SENSITIVITY) -> np.ndarray:
    """Movement forces from discrete actions.

    :param actions: ``(n_agents,)`` integers; only ``k % 5`` matters here
    :param sensitivity: a scalar or one per agent
    :return: ``(n_agents, 2)`` float64 forces
    """
    actions = np.asarray(actions)
    if actions.ndim != 1 or not np.issubdtype(actions.dtype, np.integer):
        raise ValueError(
            f"Expected integer discrete actions of shape (n_agents,), got {actions.dtype} {actions.shape}."
        )
    return MOVES[actions % MOVE_DIM] * _per_agent(sensitivity)


def continuous_to_message(actions: np.ndarray, dim_c: int) -> np.ndarray:
    """The raw message part ``a[5 : 5 + dim_c]`` of continuous actions, ``(n_agents, dim_c)``."""
    return np.asarray(actions, dtype=np.float64)[:, MOVE_DIM : MOVE_DIM + dim_c]


def discrete_to_message(actions: np.ndarray, dim_c: int) -> np.ndarray:
    """The one-hot message ``k // 5`` of discrete actions, ``(n_agents, dim_c)``."""
    actions = np.asarray(actions)
    return np.eye(dim_c)[actions // MOVE_DIM]


def _per_agent(sensitivity: float | np.ndarray) -> np.ndarray | float:
    s = np.asarray(sensitivity, dtype=np.float64)
    return s[:, None] if s.ndim == 1 else float(s)
