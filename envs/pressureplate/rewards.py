"""PressurePlate rewards and task metrics: pure functions of the grid state.

Upstream (uoe-agents/pressureplate, MIT, Trevor McInroe 2021) gives every agent its own reward.
Agent ``i``'s target is plate ``i``; the last agent's target is the goal. Rooms are numbered from
the bottom (room 0, where everyone starts) to the top (room ``n_rooms - 1``, the goal's room).

- The code's version (upstream ``_get_rewards``, the default here): in its target's room an agent
  gets ``-L1(target - position) / 10`` (upstream's fixed ``max_dist = L1((0, 0), (2, 8)) = 10``),
  elsewhere ``room - (n_rooms - 1)``, whichever side of its room it is on.
- The README's version: ``-L1 / 10`` in the target's room, elsewhere minus the number of rooms
  between the agent and its target's room.

The timed variant's shaped terms (:func:`timed_reward_terms`) follow the PressurePlate report's list; the
environment weighs and sums them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

REWARD_VERSIONS = ("code", "readme")


def room_table(height: int, wall_rows: Sequence[int]) -> list[int]:
    """Room index of every row ``y``: the number of wall rows at or below it (upstream's rule).

    A doorway cell (on a wall row) counts as the room above it, as upstream's
    ``_get_curr_room_reward`` does (``y > boundary`` picks the first boundary strictly above).

    :param height: number of rows
    :param wall_rows: the rows that hold walls
    """
    return [sum(1 for wall_y in wall_rows if wall_y >= y) for y in range(height)]


def upstream_rewards(
    positions: Sequence[tuple[int, int]],
    targets: Sequence[tuple[int, int]],
    rooms: Sequence[int],
    n_rooms: int,
    version: str = "code",
    distance_scale: float = 10.0,
) -> list[float]:
    """Upstream's per-agent rewards (see the module docstring).

    :param positions: each agent's cell ``(x, y)``
    :param targets: each agent's target cell (plate ``i``; the goal for the last agent)
    :param rooms: each agent's current room (from :func:`room_table`)
    :param n_rooms: number of rooms
    :param version: ``"code"`` (upstream's code) or ``"readme"`` (upstream's README)
    :param distance_scale: divisor of the in-room distance (upstream: 10)
    """
    if version not in REWARD_VERSIONS:
        raise ValueError(f"reward_version must be one of {REWARD_VERSIONS}, got {version!r}.")
    code = version == "code"
    rewards = []
    for i, ((x, y), (tx, ty), room) in enumerate(zip(positions, targets, rooms, strict=True)):
        if room == i:  # agent i's target lies in room i
            rewards.append(-(abs(tx - x) + abs(ty - y)) / distance_scale)
        elif code:
            rewards.append(float(room - (n_rooms - 1)))
        else:
            rewards.append(-float(abs(room - i)))
    return rewards


@dataclass(frozen=True)
class TimedRewardWeights:
    """Weights of the timed variant's shaped reward terms (set any to 0 to drop that term).

    :param time: per step, an agent outside the goal zone gets ``-time * d / d_max`` (``d``: its path
        length to the goal zone through the doors, ``d_max``: the largest such length on the map)
    :param checkpoint: at each checkpoint step, an agent still farther than the checkpoint's distance
        fraction from the goal zone gets ``-checkpoint``
    :param in_goal: per step, every agent gets ``in_goal * (agents in the goal zone) / n_agents``
    :param guard: an agent holding a plate gets ``guard`` for each teammate that passes the plate's
        door for the first time that step
    :param countdown: an agent gets ``countdown`` when it passes, for the first time, the door of a
        plate it pressed last, having got into the doorway before the countdown it started ran out
    :param success: every agent gets ``success`` on the step on which all agents are in the goal zone
    """

    time: float = 0.1
    checkpoint: float = 1.0
    in_goal: float = 0.1
    guard: float = 1.0
    countdown: float = 1.0
    success: float = 10.0

    @classmethod
    def make(cls, weights: TimedRewardWeights | dict[str, float] | None) -> TimedRewardWeights:
        """Weights from ``None`` (defaults), a dict of overrides, or weights themselves."""
        if weights is None:
            return cls()
        if isinstance(weights, cls):
            return weights
        known = {f.name for f in fields(cls)}
        unknown = set(weights) - known
        if unknown:
            raise ValueError(f"Unknown reward weight(s) {sorted(unknown)}: the terms are {sorted(known)}.")
        return cls(**{k: float(v) for k, v in weights.items()})

    def as_dict(self) -> dict[str, float]:
        """Term name -> weight."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def timed_reward_terms(
    distance: Sequence[float],
    max_distance: float,
    in_goal: Sequence[bool],
    step: int,
    checkpoints: Sequence[tuple[int, float]],
    pressing: Sequence[int],
    first_pass: Sequence[int],
    countdown_pass: Sequence[bool],
) -> dict[str, list[float]]:
    """The timed variant's unweighted reward terms, per agent, after a step.

    :param distance: each agent's path length to the goal zone
    :param max_distance: the normaliser ``d_max`` (> 0)
    :param in_goal: whether each agent is in the goal zone
    :param step: the number of steps taken so far in the episode (1 on the first step)
    :param checkpoints: ``(step, fraction)`` pairs: by that step, ``d / d_max`` should be at most ``fraction``
    :param pressing: per agent, the plate it holds down (and may press), or -1
    :param first_pass: per agent, the door it passed towards the goal for the first time this step, or -1
    :param countdown_pass: per agent, whether it got into that doorway on its own countdown
    :return: term name -> per-agent values
    """
    n = len(distance)
    frac = [d / max_distance for d in distance]
    zeros = [0.0] * n
    limits = [limit for at_step, limit in checkpoints if at_step == step]
    checkpoint = [-float(sum(f > limit for limit in limits)) for f in frac] if limits else zeros
    n_in_goal = sum(in_goal)
    # Teammates passing plate p's door, credited to whoever holds plate p (never to the passer itself).
    if max(first_pass) >= 0:
        guard = [
            float(sum(1 for j, door in enumerate(first_pass) if door == p and j != i)) if p >= 0 else 0.0
            for i, p in enumerate(pressing)
        ]
    else:
        guard = zeros
    return {
        "time": [0.0 if goal else -f for goal, f in zip(in_goal, frac, strict=True)],
        "checkpoint": checkpoint,
        "in_goal": [n_in_goal / n] * n,
        "guard": guard,
        "countdown": [float(c) for c in countdown_pass] if any(countdown_pass) else zeros,
        "success": [float(n_in_goal == n)] * n,
    }


def weighted_sum(terms: dict[str, list[float]], weights: Mapping[str, float]) -> list[float]:
    """``sum_k weights[k] * terms[k]`` per agent, skipping zero weights.

    :param terms: from :func:`timed_reward_terms`
    :param weights: term name -> weight (:meth:`TimedRewardWeights.as_dict`)
    """
    total = [0.0] * len(terms["time"])
    for name, weight in weights.items():
        values = terms[name]
        if weight and any(values):  # most terms are zero on most steps
            total = [t + weight * v for t, v in zip(total, values, strict=True)]
    return total


def upstream_metrics(step: int, n_in_goal: int, n_doors_open: int, furthest_room: int) -> dict[str, float]:
    """The upstream env's task metrics: success is "an agent reached the goal" (upstream's episode end)."""
    return {
        "success": float(n_in_goal > 0),
        "episode_length": float(step),
        "agents_in_goal": float(n_in_goal),
        "doors_open": float(n_doors_open),
        "furthest_room": float(furthest_room),
    }


def timed_metrics(step: int, n_in_goal: int, n_agents: int, n_doors_open: int, n_passed: int) -> dict[str, float]:
    """The timed variant's task metrics: success is "all agents in the goal zone"."""
    return {
        "success": float(n_in_goal == n_agents),
        "episode_length": float(step),
        "agents_in_goal": float(n_in_goal),
        "doors_open": float(n_doors_open),
        "doors_passed": float(n_passed),
    }
