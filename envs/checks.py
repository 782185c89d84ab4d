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


def _integral_floats(array: np.ndarray, agents: Sequence[str]) -> np.ndarray:
    """Non-integer actions as ``float64`` when each is a whole real number, else a ``ValueError`` naming the agent."""
    items = array.reshape(-1).tolist() if array.dtype.kind not in "fb" else []  # floats and bools: real numbers
    if array.dtype.kind == "c":  # astype(float64) would drop the imaginary part with a warning
        i = next((i for i, item in enumerate(items) if item.imag != 0), 0)
        problem = f"{items[i]!r}, a complex number"
    elif not all(isinstance(item, numbers.Real) for item in items):
        i = next(i for i, item in enumerate(items) if not isinstance(item, numbers.Real))
        # A string above all: "1" would otherwise become the action 1.
        problem = f"the string {items[i]!r}" if isinstance(items[i], (str, bytes)) else f"{items[i]!r}"
    else:
        check_finite_actions(array, agents)
        as_float = array.astype(np.float64)
        fractional = np.flatnonzero(as_float.reshape(-1) != np.round(as_float.reshape(-1)))
        if not len(fractional):
            return as_float
        i = int(fractional[0])
        problem = repr(float(as_float.reshape(-1)[i]))
    raise ValueError(
        f"The action of agent {agents[i % len(agents)]!r} is {problem}: discrete actions are integers, one per agent "
        "(an index into the agent's actions); pass an int or an integer array."
    )


def check_integer_actions(
    actions: np.ndarray, agents: Sequence[str], n_actions: Any = None, meaning: str = ""
) -> np.ndarray:
    """Discrete actions: one integer per agent (integral floats such as ``2.0`` are accepted), in range.

    Complex numbers, strings (``"1"``) and fractional floats are refused; a value outside the range
    is reported as it is (a ``uint64`` above ``int64``'s range too, not as the ``int64`` it wraps to).

    :param actions: ``(n_agents,)``
    :param agents: the agents' names
    :param n_actions: the number of actions (one for all, or one per agent); ``None`` checks no range
        (only that each action fits ``int64``)
    :param meaning: what the actions mean, added to the out-of-range message
    :return: the actions as integers (``int64``, or their own integer dtype when they were integers)
    :raises ValueError: naming the first agent whose action is not an integer or is out of range
    """
    array = np.asarray(actions)
    if array.dtype.kind in "iu" and n_actions is not None:
        if not ((array < 0) | (array >= n_actions)).any():  # the common case: one pass, no copy
            return array
    elif array.dtype.kind not in "iu":
        if array.dtype.kind in "US" and isinstance(actions, (list, tuple)):
            array = np.asarray(actions, dtype=object)  # numpy turned every item into text: find the one that was
        array = _integral_floats(array, agents)
    # The range is checked on the values as given (numpy compares uint64 and int64 exactly).
    if n_actions is None:
        outside = np.flatnonzero((array < -(2**63)) | (array >= 2**63))
    else:
        outside = np.flatnonzero((array < 0) | (array >= np.asarray(n_actions)))
    if len(outside):
        i = int(outside[0])
        value = int(array[i])
        if n_actions is None:
            raise ValueError(f"The action of agent {agents[i]!r} is {value}: it is outside int64's range.")
        limit = np.broadcast_to(np.asarray(n_actions), array.shape)[i]
        raise ValueError(f"The action of agent {agents[i]!r} is {value}: it must be in [0, {limit}){meaning}.")
    return array.astype(np.int64)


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


def limited_option(name: str, value: Any, limit: int, why: str, minimum: int = 1) -> int:
    """A count or size option: a whole number in ``[minimum, limit]``, for options whose memory or time per
    step grows with them.

    :param name: the option's name, for the message
    :param value: what was given
    :param limit: the largest legal value
    :param why: what grows with the option, and where the limit is set (the message says it)
    :param minimum: the smallest legal value
    :raises ValueError: for a non-integer (``inf``, ``1.5``), a value below ``minimum`` or above ``limit``
    """
    count = integer_option(name, value, minimum)
    if count > limit:
        raise ValueError(f"{name}={count} is above the limit of {limit:,} ({why}).")
    return count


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
