"""Schedules in SB3's convention: a callable of ``progress_remaining`` (1 at the start, 0 at the end).

SB3 ships :class:`~stable_baselines3.common.utils.ConstantSchedule` and
:class:`~stable_baselines3.common.utils.LinearSchedule`; the exponential one (for annealing
the Gumbel-softmax temperature) is added here, and :func:`make_schedule` builds any of them
from a float, a callable or a string such as ``"lin_1.0_0.5"`` (rl-zoo3 style).
"""

from __future__ import annotations

from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.common.utils import ConstantSchedule, FloatSchedule, LinearSchedule


class ExponentialSchedule:
    """Decay geometrically from ``start`` to ``end`` over the first ``end_fraction`` of training.

    :param start: value at ``progress_remaining = 1``
    :param end: value reached at ``progress_remaining = 1 - end_fraction`` and kept after
    :param end_fraction: the fraction of training over which the value decays
    """

    def __init__(self, start: float, end: float, end_fraction: float = 1.0) -> None:
        if start <= 0 or end <= 0:
            raise ValueError(f"An exponential schedule needs positive start and end, got {start} and {end}.")
        if not 0 < end_fraction <= 1:
            raise ValueError(f"end_fraction must be in (0, 1], got {end_fraction}.")
        self.start, self.end, self.end_fraction = start, end, end_fraction

    def __call__(self, progress_remaining: float) -> float:
        fraction = min((1.0 - progress_remaining) / self.end_fraction, 1.0)
        return float(self.start * (self.end / self.start) ** fraction)

    def __repr__(self) -> str:
        return f"ExponentialSchedule(start={self.start}, end={self.end}, end_fraction={self.end_fraction})"


def make_schedule(value: float | str | Schedule) -> Schedule:
    """Build a schedule from a float, a callable, or a string.

    Strings: ``"0.7"`` (constant), ``"lin_1.0_0.5"`` or ``"lin_1.0_0.5_0.8"`` (linear from 1.0 to
    0.5 over the first 80 % of training, all of it by default), ``"lin_1e-3"`` (rl-zoo3's form:
    linear from 1e-3 to 0 over all of training), ``"exp_1.0_0.5[_fraction]"``.

    :param value: the schedule description
    """
    if isinstance(value, str):
        kind, *numbers = value.split("_")
        try:
            args = [float(x) for x in numbers]
            if kind == "lin" and len(args) == 1:  # rl-zoo3's "lin_<start>": down to 0
                return FloatSchedule(LinearSchedule(args[0], 0.0, 1.0))
            if kind == "lin" and len(args) in (2, 3):
                return FloatSchedule(LinearSchedule(args[0], args[1], args[2] if len(args) == 3 else 1.0))
            if kind == "exp" and len(args) in (2, 3):
                return FloatSchedule(ExponentialSchedule(*args))
            if not numbers:
                return FloatSchedule(ConstantSchedule(float(kind)))
        except ValueError:
            pass
        raise ValueError(
            f"Cannot read the schedule {value!r}: use a number, 'lin_<start>[_<end>[_<fraction>]]' or "
            "'exp_<start>_<end>[_<fraction>]'."
        )
    return FloatSchedule(value)
