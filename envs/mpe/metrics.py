"""The task metrics of the MADDPG paper's MPE scenarios, as pure numpy functions.

Every function takes plain arrays (positions ``(n, 2)``, sizes ``(n,)``, messages ``(dim_c,)``)
so that it can be checked against hand-computed cases without building a world. Contact
follows mpe2's ``is_collision``: two discs touch when the distance between their centres is
strictly below the sum of their radii.
"""

from __future__ import annotations

import numpy as np


def pairwise_distances(points_a: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Euclidean distances between two sets of points.

    :param points_a: positions ``(n, d)``
    :param points_b: positions ``(m, d)``
    :return: distances ``(n, m)``
    """
    delta = np.atleast_2d(points_a)[:, None, :] - np.atleast_2d(points_b)[None, :, :]
    # Not np.linalg.norm: with a handful of agents the call overhead dominates, and this is faster.
    return np.sqrt((delta * delta).sum(axis=-1))


def contacts_between(pos_a: np.ndarray, size_a: np.ndarray, pos_b: np.ndarray, size_b: np.ndarray) -> np.ndarray:
    """Which discs of set A touch which discs of set B.

    :param pos_a: centres ``(n, 2)`` of set A
    :param size_a: radii ``(n,)`` of set A
    :param pos_b: centres ``(m, 2)`` of set B
    :param size_b: radii ``(m,)`` of set B
    :return: boolean ``(n, m)``, ``True`` where the distance is below the sum of the radii
    """
    reach = np.asarray(size_a, dtype=np.float64)[:, None] + np.asarray(size_b, dtype=np.float64)[None, :]
    return pairwise_distances(pos_a, pos_b) < reach


def count_contacts_between(pos_a: np.ndarray, size_a: np.ndarray, pos_b: np.ndarray, size_b: np.ndarray) -> int:
    """The number of (A, B) pairs in contact (predator-prey touches in simple_tag)."""
    return int(contacts_between(pos_a, size_a, pos_b, size_b).sum())


def count_collisions_within(pos: np.ndarray, size: np.ndarray) -> int:
    """The number of unordered pairs of *distinct* discs in contact.

    Every disc overlaps itself; the original MPE benchmark counted that. Only the strict
    upper triangle is counted here, so a lone disc or discs far apart give 0, and two
    overlapping discs give 1 (not 2, and not 4).

    :param pos: centres ``(n, 2)``
    :param size: radii ``(n,)``
    """
    touching = contacts_between(pos, size, pos, size)
    # The matrix is exactly symmetric: drop the diagonal, halve the rest (cheaper than np.triu).
    return (int(np.count_nonzero(touching)) - int(np.count_nonzero(touching.diagonal()))) // 2


def closest_agent_distances(agent_pos: np.ndarray, landmark_pos: np.ndarray) -> np.ndarray:
    """For each landmark, the distance to the closest agent.

    :param agent_pos: agent positions ``(n, 2)``
    :param landmark_pos: landmark positions ``(m, 2)``
    :return: distances ``(m,)``
    """
    return pairwise_distances(agent_pos, landmark_pos).min(axis=0)


def coverage_distance(agent_pos: np.ndarray, landmark_pos: np.ndarray) -> float:
    """Sum over landmarks of the distance to the closest agent (simple_spread's global cost)."""
    return float(closest_agent_distances(agent_pos, landmark_pos).sum())


def covered_landmarks(agent_pos: np.ndarray, landmark_pos: np.ndarray, radius: float) -> np.ndarray:
    """Which landmarks have some agent strictly closer than ``radius``: boolean ``(m,)``."""
    return closest_agent_distances(agent_pos, landmark_pos) < radius


def closest_distance(agent_pos: np.ndarray, target: np.ndarray) -> float:
    """The distance from ``target`` ``(2,)`` to the closest of the agents ``(n, 2)``."""
    return float(pairwise_distances(agent_pos, np.asarray(target)[None, :]).min())


def decoded_correctly(message: np.ndarray, goal_index: int) -> bool:
    """Whether a listener's message decodes to the goal: its strict maximum is at ``goal_index``.

    A tie for the maximum (an all-zero message, the "silent" state, included) decodes to
    nothing and counts as wrong, so a constant output cannot score by chance. With discrete
    actions the message is one-hot, so this is "the chosen symbol is the goal symbol".

    :param message: the listener's communication state ``(dim_c,)``
    :param goal_index: index of the ``1`` in the goal's one-hot code
    """
    message = np.asarray(message, dtype=np.float64)
    others = np.delete(message, goal_index)
    return bool(others.size == 0 or message[goal_index] > others.max())


def squared_error(message: np.ndarray, goal: np.ndarray) -> float:
    """``sum((message - goal)**2)``, the term of simple_crypto's rewards."""
    return float(np.sum(np.square(np.asarray(message, dtype=np.float64) - np.asarray(goal, dtype=np.float64))))
