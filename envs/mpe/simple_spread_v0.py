"""Cooperative navigation (the MADDPG paper's task), built on mpe2's ``simple_spread_v3``.

Agents and spaces: ``agent_0 .. agent_{N-1}`` (N=3 by default, and N landmarks); each observes
its velocity, its position, the landmarks' and the other agents' relative positions and the
others' (always zero) messages, ``6N`` values (18 for N=3); actions ``Box(0, 1, (5,))`` /
``Discrete(5)`` (no-op, left, right, down, up). Agents are discs of radius 0.15.

Reward: agent ``i`` receives ``(1 - local_ratio) * G + local_ratio * L_i`` where the global
term ``G = -sum_l min_j ||p_j - p_l||`` is the same for all agents and the local term
``L_i = -(number of other agents touching i)``. ``local_ratio`` defaults to 0.5.

Metrics in ``infos[agent]["metrics"]``:

- ``landmark_distance``: ``sum_l min_j ||p_j - p_l||`` in the current state (``-G``);
- ``landmark_distance_mean``: its mean over the states after each step of the episode so far;
- ``occupied_landmarks``: landmarks with an agent closer than 0.1 (mpe2's capture radius);
- ``collisions_step``: unordered pairs of distinct agents in contact (centre distance below
  the sum of the radii) in the current state; an agent never counts as colliding with itself;
- ``collisions``: the sum of ``collisions_step`` over the steps of the episode so far.
"""

from __future__ import annotations

from typing import Any, ClassVar

from mpe2 import simple_spread_v3
from mpe2.simple_spread.simple_spread import Scenario
from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.env import AECEnv

from ._base import MetricTracker, MPEMetricsEnv, count_option, positions, sizes
from .metrics import batch_of_one, contacts_within, pairwise_distances, spread_metrics

#: An agent closer than this to a landmark occupies it (mpe2's ``Scenario.CAPTURE_RADIUS``).
CAPTURE_RADIUS = float(Scenario.CAPTURE_RADIUS)


class SpreadMetrics(MetricTracker):
    """Landmark coverage and collisions between distinct agents."""

    totals: ClassVar[dict[str, str]] = {"collisions_step": "collisions"}
    means: ClassVar[dict[str, str]] = {"landmark_distance": "landmark_distance_mean"}

    def measure(self, world: Any) -> dict[str, float]:
        agent_pos = positions(world.agents)[None]
        landmark_distances = pairwise_distances(agent_pos, positions(world.landmarks)[None])
        contacts = contacts_within(agent_pos, sizes(world.agents))
        return batch_of_one(spread_metrics(landmark_distances, contacts, CAPTURE_RADIUS))


class raw_env(MPEMetricsEnv):
    """Cooperative navigation; see the module docstring.

    :param N: number of agents and of landmarks
    :param local_ratio: weight of the agent's own collision term (the global term gets ``1 - local_ratio``)
    :param max_cycles: steps per episode (25 in the paper)
    :param continuous_actions: ``Box`` actions if ``True`` (default), else ``Discrete``
    :param render_mode: ``None`` or ``"rgb_array"`` (headless)
    :param mpe2_kwargs: any further keyword of ``mpe2.simple_spread_v3`` (``dynamic_rescaling``,
        ``benchmark_data``, ``curriculum``, ``terminate_on_success``, ``num_agent_neighbors``,
        ``num_landmark_neighbors``)
    """

    mpe2_parallel_env = staticmethod(simple_spread_v3.parallel_env)
    tracker_class = SpreadMetrics
    env_name = "simple_spread_v0"

    def __init__(
        self,
        N: int = 3,
        local_ratio: float = 0.5,
        max_cycles: int = 25,
        continuous_actions: bool = True,
        render_mode: str | None = None,
        **mpe2_kwargs: Any,
    ) -> None:
        N = count_option("N (agents and landmarks)", N)
        if not 0.0 <= local_ratio <= 1.0:
            raise ValueError(f"local_ratio is a weight in [0, 1], got {local_ratio!r}.")
        super().__init__(
            max_cycles=max_cycles,
            continuous_actions=continuous_actions,
            render_mode=render_mode,
            N=int(N),
            local_ratio=float(local_ratio),
            **mpe2_kwargs,
        )


parallel_env = raw_env


def env(**kwargs: Any) -> AECEnv:
    """The AEC form (PettingZoo's ``parallel_to_aec``); keywords as :class:`raw_env`."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["CAPTURE_RADIUS", "SpreadMetrics", "env", "parallel_env", "raw_env"]
