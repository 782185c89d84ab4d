"""The agents' observations in the drawing tasks (pure numpy, all agents at once).

Agent i observes, in world units (float32):

===========  ====  ==============================================================
slice        size  content
===========  ====  ==============================================================
0:2          2     own velocity
2:4          2     own position
4            1     own signed distance ``D`` to the contour (> 0 inside)
5:7          2     nearest contour point minus own position
7:9          2     the polygon's area centroid minus own position
9:9+2k       2k    positions of the k nearest other agents minus own position,
                   nearest first
===========  ====  ==============================================================

``k = min(n_neighbors, n_agents - 1)``, so the size is ``9 + 2k``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_maddpg.envs.checks import limited_option

BASE_OBS_DIM = 9
#: The most agents a drawing env may have: each step sorts every agent's distances to all the others
#: (``n_agents ** 2`` of them; 1,000 agents take about 0.1 s a step, 10,000 would take about 10 s and 0.8 GB).
MAX_AGENTS = 1000


def agent_count_option(n_agents: Any) -> int:
    """``n_agents``: a whole number in ``[1, MAX_AGENTS]``."""
    why = "each step sorts every agent's distances to the others; sb3_maddpg.envs.drawing.sensors.MAX_AGENTS"
    return limited_option("n_agents", n_agents, MAX_AGENTS, why)


def observation_dim(n_agents: int, n_neighbors: int) -> int:
    return BASE_OBS_DIM + 2 * neighbor_count(n_agents, n_neighbors)


def neighbor_count(n_agents: int, n_neighbors: int) -> int:
    return max(0, min(n_neighbors, n_agents - 1))


def nearest_neighbor_offsets(pos: np.ndarray, distances: np.ndarray, k: int) -> np.ndarray:
    """Relative positions of each agent's k nearest other agents, nearest first, ``(n, 2k)``.

    Ties are broken by agent index (a stable sort), so observations are deterministic.
    """
    n = len(pos)
    if k == 0:
        return np.zeros((n, 0))
    masked = distances.copy()
    np.fill_diagonal(masked, np.inf)
    order = np.argsort(masked, axis=1, kind="stable")[:, :k]
    return (pos[order] - pos[:, None, :]).reshape(n, 2 * k)


def build_observations(
    vel: np.ndarray,
    pos: np.ndarray,
    signed_dist: np.ndarray,
    nearest: np.ndarray,
    centroid: np.ndarray,
    distances: np.ndarray,
    k: int,
) -> np.ndarray:
    """All agents' observations, ``float32 (n, 9 + 2k)`` (see the module docstring)."""
    return np.concatenate(
        [
            vel,
            pos,
            signed_dist[:, None],
            nearest - pos,
            centroid[None, :] - pos,
            nearest_neighbor_offsets(pos, distances, k),
        ],
        axis=1,
        dtype=np.float32,
    )
