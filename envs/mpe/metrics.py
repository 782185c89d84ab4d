"""The task metrics of the MADDPG paper's MPE scenarios, computed once for the single and the batched envs.

Every function takes plain arrays whose leading axes index the worlds: the batched form
(:mod:`sb3_maddpg.envs.mpe.batched`) passes its ``(n_envs, ...)`` arrays, and a single env
(``simple_<name>_v0``) passes its mpe2 world as a batch of one (:func:`batch_of_one`), so the
two forms cannot drift apart. With no leading axis the geometry functions describe one world,
which is how they are checked against hand-computed cases. Contact follows mpe2's
``is_collision``: two discs touch when the distance between their centres is strictly below
the sum of their radii.

The scenario functions (``*_metrics``) return ``{name: values}`` with one value per world; the
metric names and their meaning are listed in ``docs/envs/mpe.rst``.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np


def batch_of_one(values: Mapping[str, np.ndarray]) -> dict[str, float]:
    """The metrics of the only world of a batch of one, as Python floats (a single env's ``info["metrics"]``)."""
    return {name: float(value[0]) for name, value in values.items()}


# -- geometry --------------------------------------------------------------------------------
def pairwise_distances(points_a: np.ndarray, points_b: np.ndarray) -> np.ndarray:
    """Euclidean distances between two sets of points.

    :param points_a: positions ``(..., n, d)``
    :param points_b: positions ``(..., m, d)``
    :return: distances ``(..., n, m)``
    """
    delta = np.atleast_2d(points_a)[..., :, None, :] - np.atleast_2d(points_b)[..., None, :, :]
    square = delta * delta
    # Not np.linalg.norm, nor a sum over an axis of 2: with a handful of agents the call overhead dominates.
    if square.shape[-1] == 2:
        return np.sqrt(square[..., 0] + square[..., 1])
    return np.sqrt(square.sum(axis=-1))


def contacts_between(pos_a: np.ndarray, size_a: np.ndarray, pos_b: np.ndarray, size_b: np.ndarray) -> np.ndarray:
    """Which discs of set A touch which discs of set B.

    :param pos_a: centres ``(..., n, 2)`` of set A
    :param size_a: radii ``(n,)`` of set A
    :param pos_b: centres ``(..., m, 2)`` of set B
    :param size_b: radii ``(m,)`` of set B
    :return: boolean ``(..., n, m)``, ``True`` where the distance is below the sum of the radii
    """
    reach = np.asarray(size_a, dtype=np.float64)[:, None] + np.asarray(size_b, dtype=np.float64)[None, :]
    return pairwise_distances(pos_a, pos_b) < reach


def contacts_within(pos: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Which pairs of *distinct* discs of one set touch: boolean ``(..., n, n)``, symmetric, with a false diagonal.

    Every disc overlaps itself; the original MPE benchmark counted that. The diagonal is
    dropped here, so a lone disc or discs far apart touch nothing.

    :param pos: centres ``(..., n, 2)``
    :param size: radii ``(n,)``
    """
    return contacts_between(pos, size, pos, size) & ~np.eye(len(size), dtype=bool)


def count_contacts_between(pos_a: np.ndarray, size_a: np.ndarray, pos_b: np.ndarray, size_b: np.ndarray) -> np.ndarray:
    """The number of (A, B) pairs in contact (predator-prey touches in simple_tag), ``(...)``."""
    return np.count_nonzero(contacts_between(pos_a, size_a, pos_b, size_b), axis=(-2, -1))


def count_collisions_within(pos: np.ndarray, size: np.ndarray) -> np.ndarray:
    """The number of unordered pairs of distinct discs in contact, ``(...)``: two overlapping discs give 1."""
    return _pairs(contacts_within(pos, size))


def _pairs(contacts: np.ndarray) -> np.ndarray:
    """Unordered pairs of a symmetric contact relation in which each pair appears twice, ``(...)``."""
    return np.count_nonzero(contacts, axis=(-2, -1)) // 2


def closest_agent_distances(agent_pos: np.ndarray, landmark_pos: np.ndarray) -> np.ndarray:
    """For each landmark, the distance to the closest agent.

    :param agent_pos: agent positions ``(..., n, 2)``
    :param landmark_pos: landmark positions ``(..., m, 2)``
    :return: distances ``(..., m)``
    """
    return pairwise_distances(agent_pos, landmark_pos).min(axis=-2)


def coverage_distance(agent_pos: np.ndarray, landmark_pos: np.ndarray) -> np.ndarray:
    """Sum over landmarks of the distance to the closest agent (simple_spread's global cost), ``(...)``."""
    return closest_agent_distances(agent_pos, landmark_pos).sum(axis=-1)


def covered_landmarks(agent_pos: np.ndarray, landmark_pos: np.ndarray, radius: float | np.ndarray) -> np.ndarray:
    """Which landmarks have some agent strictly closer than ``radius`` (a scalar or ``(..., 1)``): bool ``(..., m)``."""
    return closest_agent_distances(agent_pos, landmark_pos) < radius


def closest_distance(agent_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The distance from ``target`` ``(..., 2)`` to the closest of the agents ``(..., n, 2)``, ``(...)``."""
    return pairwise_distances(agent_pos, np.asarray(target)[..., None, :]).min(axis=(-2, -1))


def decoded_correctly(message: np.ndarray, goal_index: int | np.ndarray) -> np.ndarray:
    """Whether a listener's message decodes to the goal: its strict maximum is at ``goal_index``, bool ``(...)``.

    A tie for the maximum (an all-zero message, the "silent" state, included) decodes to
    nothing and counts as wrong, so a constant output cannot score by chance. With discrete
    actions the message is one-hot, so this is "the chosen symbol is the goal symbol".

    :param message: the listener's communication state ``(..., dim_c)``
    :param goal_index: index of the ``1`` in the goal's one-hot code, ``(...)``
    """
    message = np.asarray(message, dtype=np.float64)
    goal_index = np.asarray(goal_index)[..., None]
    at_goal = np.take_along_axis(message, goal_index, axis=-1)[..., 0]
    others = np.where(np.arange(message.shape[-1]) == goal_index, -np.inf, message)
    return at_goal > others.max(axis=-1)


def squared_error(message: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """``sum((message - goal)**2)`` over the last axis, the term of simple_crypto's rewards, ``(...)``."""
    return np.square(np.asarray(message, dtype=np.float64) - np.asarray(goal, dtype=np.float64)).sum(axis=-1)


# -- the scenarios ---------------------------------------------------------------------------
def speaker_listener_metrics(
    listener_pos: np.ndarray,
    listener_size: float,
    landmark_pos: np.ndarray,
    landmark_size: np.ndarray,
    target: np.ndarray,
) -> dict[str, np.ndarray]:
    """Distance of the listener to the target landmark, whether it is on it, touches it, or is nearest it.

    :param listener_pos: ``(n_worlds, 2)``
    :param listener_size: the listener's radius
    :param landmark_pos: ``(n_worlds, n_landmarks, 2)``
    :param landmark_size: ``(n_landmarks,)``
    :param target: ``(n_worlds,)`` index of the target among the landmarks
    """
    rows = np.arange(len(target))
    to_landmarks = pairwise_distances(listener_pos[:, None], landmark_pos)[:, 0]
    distance = to_landmarks[rows, target]
    target_size = landmark_size[target]
    nearest_other = np.where(np.arange(landmark_pos.shape[1]) == target[:, None], np.inf, to_landmarks).min(axis=1)
    return {
        "target_distance": distance,
        "target_reached": (distance < target_size).astype(float),
        "target_touched": (distance < target_size + listener_size).astype(float),
        "target_nearest": (distance < nearest_other).astype(float),
    }


def spread_metrics(
    landmark_distances: np.ndarray, agent_contacts: np.ndarray, capture_radius: float
) -> dict[str, np.ndarray]:
    """Landmark coverage and collisions between distinct agents.

    :param landmark_distances: ``(n_worlds, n_agents, n_landmarks)``
    :param agent_contacts: ``(n_worlds, n_agents, k)`` bool, each agent's contacts with the others
        (:func:`contacts_within`'s ``k = n_agents``, or the other agents only, ``k = n_agents - 1``)
    :param capture_radius: a landmark is occupied when an agent is closer than this
    """
    closest = landmark_distances.min(axis=1)
    return {
        "landmark_distance": closest.sum(axis=1),
        "occupied_landmarks": np.count_nonzero(closest < capture_radius, axis=1).astype(float),
        "collisions_step": _pairs(agent_contacts).astype(float),
    }


def tag_metrics(touches: np.ndarray) -> dict[str, np.ndarray]:
    """Predator-prey contacts.

    :param touches: ``(n_worlds, n_prey, n_predators)`` bool, which predators touch which prey
    """
    return {"touches_step": np.count_nonzero(touches, axis=(1, 2)).astype(float)}


def push_metrics(good_pos: np.ndarray, adversary_pos: np.ndarray, goal_pos: np.ndarray) -> dict[str, np.ndarray]:
    """Distances of the good agents and of the adversaries to the goal landmark (the closest of each).

    :param good_pos: ``(n_worlds, n_good, 2)``
    :param adversary_pos: ``(n_worlds, n_adversaries, 2)``
    :param goal_pos: ``(n_worlds, 2)``
    """
    return {
        "agent_goal_distance": closest_distance(good_pos, goal_pos),
        "adversary_goal_distance": closest_distance(adversary_pos, goal_pos),
    }


def adversary_metrics(
    good_pos: np.ndarray, adversary_pos: np.ndarray, landmark_pos: np.ndarray, goal: np.ndarray, reach: np.ndarray
) -> dict[str, np.ndarray]:
    """Who reaches the goal, and whether the good agents cover every landmark.

    :param good_pos: ``(n_worlds, n_good, 2)``
    :param adversary_pos: ``(n_worlds, n_adversaries, 2)``
    :param landmark_pos: ``(n_worlds, n_landmarks, 2)``
    :param goal: ``(n_worlds,)`` index of the goal among the landmarks
    :param reach: ``(n_worlds,)`` the distance below which the goal (or a landmark) is reached
    """
    goal_pos = landmark_pos[np.arange(len(goal)), goal]
    good_distance = closest_distance(good_pos, goal_pos)
    adversary_distance = closest_distance(adversary_pos, goal_pos)
    return {
        "good_target_distance": good_distance,
        "adversary_target_distance": adversary_distance,
        "good_success": (good_distance < reach).astype(float),
        "adversary_success": (adversary_distance < reach).astype(float),
        "landmarks_covered": covered_landmarks(good_pos, landmark_pos, reach[:, None]).all(axis=1).astype(float),
    }


def crypto_metrics(
    bob_message: np.ndarray, eve_message: np.ndarray, goal: np.ndarray, goal_index: np.ndarray
) -> dict[str, np.ndarray]:
    """Bob's and Eve's reconstruction of the goal message.

    :param bob_message: ``(n_worlds, dim_c)``
    :param eve_message: ``(n_worlds, dim_c)``
    :param goal: ``(n_worlds, dim_c)`` the goal's one-hot colour
    :param goal_index: ``(n_worlds,)`` the index of its ``1``
    """
    return {
        "bob_correct": decoded_correctly(bob_message, goal_index).astype(float),
        "eve_correct": decoded_correctly(eve_message, goal_index).astype(float),
        "bob_error": squared_error(bob_message, goal),
        "eve_error": squared_error(eve_message, goal),
    }
