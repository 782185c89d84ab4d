"""Checks the envs share: actions refused before they touch the world's state, and integer options.

A NaN or inf action used to reach the physics, so the env blamed itself ("fix the env") and every
later step failed until ``reset()``. Each family's ``step`` calls :func:`check_finite_actions`
first: the error names the agent, and the env, left as it was, takes the next valid action.
numpy only (no torch or SB3 here).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np


def _total(action: Any) -> float:
    # In the array's own dtype: a float32 sum that overflows is checked value by value before any refusal.
    if type(action) is np.ndarray:  # the method skips np.sum's dispatch: this runs every step
        return 0.0 if action.dtype.kind in "iub" else float(action.sum())
    if isinstance(action, (int, np.integer)):  # integers are always finite
        return 0.0
    return float(np.sum(action))


def _finite(action: Any) -> bool:
    array = np.asarray(action)
    return array.dtype.kind in "iub" or bool(np.isfinite(array.astype(np.float64)).all())


def check_finite_actions(actions: Mapping[str, Any] | np.ndarray, agents: Sequence[str], agent_axis: int = 0) -> None:
    """Raise a ``ValueError`` naming the first agent whose action holds a NaN or an inf.

    One reduction in the common case: a non-finite value anywhere makes the sum non-finite (and a
    sum that overflows is checked value by value before anything is refused).

    :param actions: one action per agent (a dict), or an array with the agents along ``agent_axis``
        (``(n_agents, ...)``, or ``(n_envs, n_agents, ...)`` with ``agent_axis=1``)
    :param agents: the agents' names, in the order of the array's agent axis (or the dict's agents)
    :param agent_axis: where the agents are in an array
    :raises ValueError: before the env has changed anything, so it still takes a valid action
    """
    try:
        if isinstance(actions, Mapping):
            if math.isfinite(sum(map(_total, actions.values()))):
                return
            bad = [agent for agent in agents if agent in actions and not _finite(actions[agent])]
        else:
            if math.isfinite(_total(actions)):
                return
            array = np.moveaxis(np.asarray(actions, dtype=np.float64), agent_axis, 0)
            per_agent = np.isfinite(array.reshape(array.shape[0], -1)).all(axis=1)
            bad = [agents[i] for i in np.flatnonzero(~per_agent)]
    except (TypeError, ValueError):  # not numbers at all: the env's own shape and type checks report it
        return
    if bad:
        raise ValueError(
            f"The action of agent {bad[0]!r} holds a NaN or inf: actions must be finite numbers. The env was not "
            "stepped and still takes a valid action; check the policy's outputs (SB3's VecCheckNan finds the step)."
        )


def check_integer_actions(
    actions: np.ndarray, agents: Sequence[str], n_actions: Any = None, meaning: str = ""
) -> np.ndarray:
    """Discrete actions: one integer per agent (integral floats such as ``2.0`` are accepted), in range.

    :param actions: ``(n_agents,)``
    :param agents: the agents' names
    :param n_actions: the number of actions (one for all, or one per agent); ``None`` checks no range
    :param meaning: what the actions mean, added to the out-of-range message
    :return: the actions as integers (``int64``, or their own integer dtype when they were integers)
    :raises ValueError: naming the first agent whose action is not an integer or is out of range
    """
    array = np.asarray(actions)
    if array.dtype.kind in "iu" and n_actions is not None:
        if not ((array < 0) | (array >= n_actions)).any():  # the common case: one pass, no copy
            return array
    elif array.dtype.kind not in "iu":
        check_finite_actions(array, agents)
        try:
            as_float = array.astype(np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"Discrete actions must be integers, one per agent; got {actions!r}.") from None
        fractional = np.flatnonzero(as_float != np.round(as_float))
        if len(fractional):
            i = int(fractional[0])
            raise ValueError(
                f"The action of agent {agents[i]!r} is {float(as_float[i])!r}: discrete actions are integers "
                "(an index into the agent's actions)."
            )
        array = as_float
    array = array.astype(np.int64)
    if n_actions is not None:
        outside = np.flatnonzero((array < 0) | (array >= np.asarray(n_actions)))
        if len(outside):
            i = int(outside[0])
            limit = np.broadcast_to(np.asarray(n_actions), array.shape)[i]
            raise ValueError(f"The action of agent {agents[i]!r} is {array[i]}: it must be in [0, {limit}){meaning}.")
    return array


def integer_option(name: str, value: Any, minimum: int | None = None) -> int:
    """An integer-valued option: an int, a numpy integer or an integral float (``3.0``); never ``2.7``.

    :param name: the option's name, for the message
    :param value: what was given
    :param minimum: the smallest legal value (``None``: any)
    :raises ValueError: for a non-integer (it used to be truncated silently) or a value below ``minimum``
    """
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and math.isfinite(value)
    if not ok or int(value) != value or (minimum is not None and value < minimum):
        kind = {None: "an integer", 0: "a non-negative integer", 1: "a positive integer"}.get(
            minimum, f"an integer >= {minimum}"
        )
        raise ValueError(f"{name} must be {kind}, got {value!r}.")
    return int(value)


def number_option(name: str, value: Any, minimum: float | None = None, strictly: bool = False) -> float:
    """A finite real option, optionally bounded below.

    :param name: the option's name, for the message
    :param value: what was given
    :param minimum: the bound (``None``: any finite number)
    :param strictly: the value must exceed ``minimum`` (else it may equal it)
    :raises ValueError: for NaN, inf, a non-number or a value under the bound
    """
    ok = isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_)) and math.isfinite(value)
    if ok and minimum is not None:
        ok = value > minimum if strictly else value >= minimum
    if not ok:
        bound = "a finite number" if minimum is None else f"{'>' if strictly else '>='} {minimum:g}, a finite number"
        raise ValueError(f"{name} must be {bound}; got {value!r}.")
    return float(value)
