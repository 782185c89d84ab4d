"""Physical deception (the MADDPG paper's task), built on mpe2's ``simple_adversary_v3``.

Agents and spaces (N=2 by default: N good agents, N landmarks, one adversary; no collisions):

- ``adversary_0`` observes the landmarks' and the other agents' relative positions
  (``2N + 2N`` = 8 values) but not which landmark is the goal;
- ``agent_0 .. agent_{N-1}`` observe the goal's relative position, the landmarks' and the
  other agents' relative positions (``2 + 2N + 2N`` = 10 values).

Actions ``Box(0, 1, (5,))`` / ``Discrete(5)`` for every agent.

Reward: the good agents share ``-min_i d(good_i, goal) + d(adversary, goal)``; the adversary
receives ``-d(adversary, goal)`` on its own (``d`` is the Euclidean distance).

Metrics in ``infos[agent]["metrics"]`` (``reach`` is twice the goal landmark's size, 0.16: the
proximity threshold of mpe2's unshaped reward):

- ``good_target_distance``: ``min_i d(good_i, goal)`` in the current state;
- ``adversary_target_distance``: ``d(adversary, goal)`` in the current state;
- ``good_success``: 1.0 when ``good_target_distance < reach``, else 0.0;
- ``adversary_success``: 1.0 when ``adversary_target_distance < reach``, else 0.0;
- ``landmarks_covered``: 1.0 when every landmark has a good agent closer than ``reach`` (the
  adversary cannot tell the goal from the decoys: the paper's "deceived"), else 0.0;
- ``good_target_distance_mean`` / ``adversary_target_distance_mean``: means over the states
  after each step of the episode so far.

On the last step the success values are the paper's per-episode success rates.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from mpe2 import simple_adversary_v3
from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.env import AECEnv

from ._base import MetricTracker, MPEMetricsEnv, count_option, positions
from .metrics import adversary_metrics, batch_of_one

#: An agent reaches a landmark when closer than this many landmark sizes (mpe2's unshaped reward).
REACH_IN_SIZES = 2.0


class AdversaryMetrics(MetricTracker):
    """Who reaches the goal, and whether the good agents cover every landmark."""

    means: ClassVar[dict[str, str]] = {
        "good_target_distance": "good_target_distance_mean",
        "adversary_target_distance": "adversary_target_distance_mean",
    }

    def measure(self, world: Any) -> dict[str, float]:
        goal = world.agents[0].goal_a
        goal_index = next(i for i, landmark in enumerate(world.landmarks) if landmark is goal)
        good = positions([agent for agent in world.agents if not agent.adversary])
        adversaries = positions([agent for agent in world.agents if agent.adversary])
        return batch_of_one(
            adversary_metrics(
                good[None],
                adversaries[None],
                positions(world.landmarks)[None],
                np.array([goal_index]),
                np.array([REACH_IN_SIZES * goal.size]),
            )
        )


class raw_env(MPEMetricsEnv):
    """Physical deception; see the module docstring.

    :param N: number of good agents and of landmarks (one adversary)
    :param max_cycles: steps per episode (25 in the paper)
    :param continuous_actions: ``Box`` actions if ``True`` (default), else ``Discrete``
    :param render_mode: ``None`` or ``"rgb_array"`` (headless)
    :param mpe2_kwargs: any further keyword of ``mpe2.simple_adversary_v3`` (``dynamic_rescaling``,
        ``benchmark_data``, ``num_agent_neighbors``, ``num_landmark_neighbors``)
    """

    mpe2_parallel_env = staticmethod(simple_adversary_v3.parallel_env)
    tracker_class = AdversaryMetrics
    env_name = "simple_adversary_v0"
    # The paper's good-agent success (the adversary's is the metric adversary_success).
    success_metric = "good_success"

    def __init__(
        self,
        N: int = 2,
        max_cycles: int = 25,
        continuous_actions: bool = True,
        render_mode: str | None = None,
        **mpe2_kwargs: Any,
    ) -> None:
        N = count_option("N (good agents and landmarks)", N)
        super().__init__(
            max_cycles=max_cycles,
            continuous_actions=continuous_actions,
            render_mode=render_mode,
            N=int(N),
            **mpe2_kwargs,
        )


parallel_env = raw_env


def env(**kwargs: Any) -> AECEnv:
    """The AEC form (PettingZoo's ``parallel_to_aec``); keywords as :class:`raw_env`."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["REACH_IN_SIZES", "AdversaryMetrics", "env", "parallel_env", "raw_env"]
