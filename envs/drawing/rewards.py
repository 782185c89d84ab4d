"""Rewards and metrics of the drawing tasks, as pure functions of signed distances and agent distances.

Nataraj and Pai's rewards (every agent gets the shared term, plus its own collision penalty):

- tracing: ``r_i = -sum_j |D_j| - t_i``;
- filling: ``r_i = sum_j D_j - t_i``;

where ``D_j`` is agent j's signed distance to the contour and ``t_i`` the number of *other*
agents that agent i overlaps. The optional spreading penalty (Nataraj and Pai's proposal against
clustering) adds ``-w * sum_{j != i} max(0, 1 - d_ij / spread_radius)`` to the local term.
"""

from __future__ import annotations

import numpy as np

MODES = ("trace", "fill")


def shared_reward(mode: str, signed_dist: np.ndarray) -> float:
    """The team term: ``-sum |D|`` for tracing, ``sum D`` for filling (the sum of the agents' own terms)."""
    return float(difference_rewards(mode, signed_dist).sum())


def difference_rewards(mode: str, signed_dist: np.ndarray) -> np.ndarray:
    """Each agent's difference reward of the shared term, ``G - G_{-i}`` (G without agent i's term).

    The shared term is a sum over agents, so this is agent i's own term: ``-|D_i|`` for tracing,
    ``D_i`` for filling. Its gradient for agent i is the shared term's, without the other 19
    agents' noise; the team sum of these is the shared term.
    """
    if mode == "trace":
        return -np.abs(signed_dist).astype(np.float64)
    if mode == "fill":
        return np.asarray(signed_dist, dtype=np.float64)
    raise ValueError(f"mode must be one of {MODES}, got {mode!r}.")


def collision_matrix(distances: np.ndarray, radii: np.ndarray | float) -> np.ndarray:
    """Which pairs of distinct agents overlap: ``d_ij < r_i + r_j``, false on the diagonal."""
    if np.ndim(radii) == 0:
        touching = distances < 2.0 * float(radii)
    else:
        radii = np.asarray(radii, dtype=np.float64)
        touching = distances < radii[:, None] + radii[None, :]
    np.fill_diagonal(touching, False)
    return touching


def collision_counts(distances: np.ndarray, radii: np.ndarray | float) -> np.ndarray:
    """``t_i``: how many other agents each agent overlaps (never counting itself), ``(n,)`` int."""
    return np.count_nonzero(collision_matrix(distances, radii), axis=1)


def crowding(distances: np.ndarray, spread_radius: float) -> np.ndarray:
    """``sum_{j != i} max(0, 1 - d_ij / spread_radius)``: 0 when no other agent is closer than the radius."""
    if spread_radius <= 0:
        raise ValueError(f"spread_radius must be positive, got {spread_radius}.")
    closeness = np.maximum(1.0 - distances / spread_radius, 0.0)
    np.fill_diagonal(closeness, 0.0)
    return closeness.sum(axis=1)


def local_penalty(collisions: np.ndarray, crowd: np.ndarray | None = None, spread_penalty: float = 0.0) -> np.ndarray:
    """Each agent's own term: ``-t_i - spread_penalty * crowding_i``."""
    local = -collisions.astype(np.float64)
    if spread_penalty and crowd is not None:
        local = local - spread_penalty * crowd
    return local


def agent_rewards(shared: float | np.ndarray, local: np.ndarray, local_ratio: float | None = None) -> np.ndarray:
    """Combine the shared (a scalar, or one difference reward per agent) and the local terms.

    :param local_ratio: ``None`` (Nataraj and Pai): ``shared + local``; a float in ``[0, 1]`` (mpe2's
        simple_spread convention): ``(1 - local_ratio) * shared + local_ratio * local``
    """
    if local_ratio is None:
        return shared + local
    return (1.0 - local_ratio) * shared + local_ratio * local


# -- metrics ----------------------------------------------------------------------------------
def tracing_metrics(signed_dist: np.ndarray, coverage: float, contour_tolerance: float) -> dict[str, float]:
    """Tracing: the covered fraction of the contour, the fraction of agents on it, and mean ``|D|``.

    :param coverage: the fraction of contour length within the coverage radius of some agent
    :param contour_tolerance: an agent is on the contour when ``|D| <= contour_tolerance``
    """
    abs_d = np.abs(signed_dist)
    n = len(signed_dist)
    return {
        "coverage": float(coverage),
        "on_contour": int(np.count_nonzero(abs_d <= contour_tolerance)) / n,
        "mean_abs_distance": float(abs_d.sum()) / n,
    }


def filling_metrics(signed_dist: np.ndarray) -> dict[str, float]:
    """Filling: the fraction of agents strictly inside the contour, and mean ``D``."""
    n = len(signed_dist)
    return {
        "inside": int(np.count_nonzero(signed_dist > 0)) / n,
        "mean_distance": float(signed_dist.sum()) / n,
    }
