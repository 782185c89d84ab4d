"""Tightly coupled rewards of the rover domain: pure numpy functions, no state.

A POI is *observed* at a step when at least ``coupling`` rovers are within its activation
distance at once. Its value at that step depends on the capture model (:data:`CAPTURE_MODELS`):

- ``"continuous"`` (default): ``V_i / mean(d_1..d_k)``, the mean over the ``k = coupling``
  closest rovers, each distance clipped below at ``min_distance`` (so the most a POI gives is
  ``V_i / min_distance``; with ``V_i = 1`` and ``min_distance = 1`` the oracle G of 10 POIs is 10);
- ``"binary"``: ``V_i / sum(V)``, so G is the fraction of the total value observed.

The global reward G of a trajectory is ``sum_i max_t value_i(t)``: each POI counts once, at its
best step. The per-rover rewards (:data:`REWARD_TYPES`) are computed on the same trajectory:

- ``"global"``: G for every rover;
- ``"difference"``: ``D_j = G(z) - G(z without rover j)``;
- ``"dpp"``: D++ (Rahmattalabi, Yliniemi and Tumer, 2016): ``D++_j(n) = (G(z + n copies of rover j)
  - G(z)) / n`` for ``n = 1 .. coupling - 1``; the rover gets the ``D++_j(n)`` of the smallest ``n``
  that exceeds ``D_j``, or ``D_j`` when none does (with coupling 2 this is ``max(D_j, D++_j(1))``);
- ``"local"``: what rover j alone would get with coupling 1, ``sum_i max_t V_i / max(d_ij, min_distance)``
  over the steps it is within the activation distance (or ``V_i / sum(V)`` when binary).

The env keeps, per POI and per counterfactual team, the best value so far; a step's reward is
the change of the rover's episode reward (``R_t - R_{t-1}``), so the per-step rewards of an
episode sum to its episode reward (:func:`trajectory_rewards`).
"""

from __future__ import annotations

import numpy as np

CAPTURE_MODELS = ("continuous", "binary")
REWARD_TYPES = ("global", "difference", "dpp", "local")


def rover_poi_distances(rover_positions: np.ndarray, poi_positions: np.ndarray) -> np.ndarray:
    """Euclidean distances from rovers to POIs.

    :param rover_positions: ``(..., n_rovers, 2)``
    :param poi_positions: ``(n_pois, 2)``
    :return: ``(..., n_rovers, n_pois)``
    """
    offsets = poi_positions - rover_positions[..., :, None, :]
    return np.sqrt(np.sum(offsets * offsets, axis=-1))


def poi_step_values(
    distances: np.ndarray,
    poi_values: np.ndarray,
    coupling: int = 2,
    activation_distance: float = 4.0,
    capture: str = "continuous",
    min_distance: float = 1.0,
) -> np.ndarray:
    """Each POI's value at one step, for one team of rovers (or a stack of teams).

    :param distances: ``(..., n_rovers, n_pois)`` rover-to-POI distances; ``inf`` marks an absent rover
    :param poi_values: ``(n_pois,)`` the POIs' values
    :param coupling: how many rovers must be within the activation distance at once
    :param activation_distance: a rover observes a POI from at most this distance (inclusive)
    :param capture: one of :data:`CAPTURE_MODELS`
    :param min_distance: distances are clipped below at this value in the continuous value
    :return: ``(..., n_pois)`` values, 0 where the POI is not observed
    """
    if capture not in CAPTURE_MODELS:
        raise ValueError(f"capture must be one of {CAPTURE_MODELS}, got {capture!r}.")
    if distances.shape[-2] < coupling:
        return np.zeros(distances.shape[:-2] + distances.shape[-1:])
    # After the partition the first `coupling` rows hold the closest rovers; the POI is observed
    # exactly when the coupling-th closest is within the activation distance.
    closest = np.partition(distances, coupling - 1, axis=-2)
    observed = closest[..., coupling - 1, :] <= activation_distance
    if capture == "binary":
        return observed * (poi_values / np.sum(poi_values))
    clipped = np.maximum(closest[..., :coupling, :], min_distance)
    summed = clipped[..., 0, :]
    for rank in range(1, coupling):  # a few row additions beat one sum(axis=-2) on tiny arrays
        summed = summed + clipped[..., rank, :]
    # Unobserved POIs may have an infinite sum (absent rovers): V / inf is 0, never NaN.
    return observed * (poi_values * coupling / summed)


def local_step_values(
    distances: np.ndarray,
    poi_values: np.ndarray,
    activation_distance: float = 4.0,
    capture: str = "continuous",
    min_distance: float = 1.0,
) -> np.ndarray:
    """Each rover's own value of each POI at one step, as if the coupling were 1.

    :param distances: ``(..., n_rovers, n_pois)`` rover-to-POI distances
    :param poi_values: ``(n_pois,)``
    :param activation_distance: a rover observes a POI from at most this distance
    :param capture: one of :data:`CAPTURE_MODELS`
    :param min_distance: distances are clipped below at this value
    :return: ``(..., n_rovers, n_pois)``
    """
    return poi_step_values(distances[..., None, :], poi_values, 1, activation_distance, capture, min_distance)


def counterfactual_distances(
    distances: np.ndarray, coupling: int = 2, removals: bool = True, additions: bool = True
) -> np.ndarray:
    """Stack the real team with the counterfactual teams that D and D++ need.

    The variants along axis -3 are: 0 the real team; ``1 + j`` the team without rover j (when
    ``removals``); then, when ``additions``, for ``n = 1 .. coupling - 1`` and each rover j, the team
    with n extra copies of rover j at index ``1 + R * removals + (n - 1) * R + j``. Absent rovers
    are rows of ``inf`` (never within any distance).

    :param distances: ``(..., n_rovers, n_pois)``
    :param coupling: the coupling (it bounds the number of copies)
    :param removals: include the teams without each rover
    :param additions: include the teams with extra copies of each rover
    :return: ``(..., n_variants, n_rovers + extra, n_pois)``, ``extra = coupling - 1`` with additions else 0
    """
    *lead, n_rovers, n_pois = distances.shape
    extra = coupling - 1 if additions else 0
    padding = np.full((*lead, extra, n_pois), np.inf)
    team = np.concatenate((distances, padding), axis=-2)
    variants = [team[..., None, :, :]]
    rovers = np.arange(n_rovers)
    per_rover = (*lead, n_rovers, n_rovers + extra, n_pois)
    if removals:
        removed = np.broadcast_to(team[..., None, :, :], per_rover).copy()
        removed[..., rovers, rovers, :] = np.inf
        variants.append(removed)
    for n in range(1, extra + 1):
        added = np.broadcast_to(team[..., None, :, :], per_rover).copy()
        for copy_index in range(n):
            added[..., rovers, n_rovers + copy_index, :] = distances
        variants.append(added)
    return np.concatenate(variants, axis=-3)


def rewards_from_totals(totals: np.ndarray, reward_type: str, n_rovers: int, coupling: int) -> np.ndarray:
    """Per-rover rewards from the G of each variant of :func:`counterfactual_distances`.

    :param totals: ``(..., n_variants)`` the G of each team variant (``[G]`` alone suffices for ``"global"``;
        removals for ``"difference"``; removals and additions for ``"dpp"``); leading dimensions index worlds
    :param reward_type: ``"global"``, ``"difference"`` or ``"dpp"`` (``"local"`` needs no counterfactuals)
    :param n_rovers: number of rovers
    :param coupling: the coupling
    :return: ``(..., n_rovers)`` rewards
    """
    team_g = totals[..., :1]
    if reward_type == "global":
        return np.repeat(team_g, n_rovers, axis=-1)
    difference = team_g - totals[..., 1 : 1 + n_rovers]
    if reward_type == "difference":
        return difference
    if reward_type != "dpp":
        raise ValueError(f"reward_type must be 'global', 'difference' or 'dpp' here, got {reward_type!r}.")
    if coupling < 2:
        return difference
    copies = np.arange(1, coupling)[:, None]
    lead = totals.shape[:-1]
    dpp = (totals[..., 1 + n_rovers :].reshape(*lead, coupling - 1, n_rovers) - team_g[..., None]) / copies
    better = dpp > difference[..., None, :]
    first_better = np.argmax(better, axis=-2)[..., None, :]
    chosen = np.take_along_axis(dpp, first_better, axis=-2)[..., 0, :]
    return np.where(better.any(axis=-2), chosen, difference)


def trajectory_rewards(
    rover_trajectory: np.ndarray,
    poi_positions: np.ndarray,
    poi_values: np.ndarray,
    reward_type: str = "global",
    coupling: int = 2,
    activation_distance: float = 4.0,
    capture: str = "continuous",
    min_distance: float = 1.0,
) -> np.ndarray:
    """Every rover's episode reward for a whole trajectory (the reference the env's steps sum to).

    :param rover_trajectory: ``(n_steps, n_rovers, 2)`` positions at the scored steps
    :param poi_positions: ``(n_pois, 2)``
    :param poi_values: ``(n_pois,)``
    :param reward_type: one of :data:`REWARD_TYPES`
    :param coupling: rovers needed at once to observe a POI
    :param activation_distance: observation distance of a POI
    :param capture: one of :data:`CAPTURE_MODELS`
    :param min_distance: distances are clipped below at this value
    :return: ``(n_rovers,)`` episode rewards
    """
    if reward_type not in REWARD_TYPES:
        raise ValueError(f"reward_type must be one of {REWARD_TYPES}, got {reward_type!r}.")
    rover_trajectory = np.asarray(rover_trajectory, dtype=np.float64)
    poi_values = np.asarray(poi_values, dtype=np.float64)
    distances = rover_poi_distances(rover_trajectory, np.asarray(poi_positions, dtype=np.float64))
    if reward_type == "local":
        values = local_step_values(distances, poi_values, activation_distance, capture, min_distance)
        return values.max(axis=0).sum(axis=-1)
    stacked = counterfactual_distances(
        distances, coupling, removals=reward_type != "global", additions=reward_type == "dpp"
    )
    values = poi_step_values(stacked, poi_values, coupling, activation_distance, capture, min_distance)
    totals = values.max(axis=0).sum(axis=-1)
    return rewards_from_totals(totals, reward_type, rover_trajectory.shape[1], coupling)


def global_reward(
    rover_trajectory: np.ndarray,
    poi_positions: np.ndarray,
    poi_values: np.ndarray,
    coupling: int = 2,
    activation_distance: float = 4.0,
    capture: str = "continuous",
    min_distance: float = 1.0,
) -> float:
    """The team's G for a whole trajectory (see :func:`trajectory_rewards` for the parameters)."""
    rewards = trajectory_rewards(
        rover_trajectory, poi_positions, poi_values, "global", coupling, activation_distance, capture, min_distance
    )
    return float(rewards[0])
