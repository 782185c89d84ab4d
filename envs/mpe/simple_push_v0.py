"""Keep-away (the MADDPG paper's task), built on mpe2's ``simple_push_v3``.

Agents and spaces: ``adversary_0`` observes its velocity and the relative positions of the two
landmarks and of the other agent (8 values) but not which landmark is the goal; ``agent_0``
observes its velocity, the goal's relative position, its own colour (which encodes the goal),
the landmarks' relative positions and colours and the adversary's relative position
(19 values). Actions ``Box(0, 1, (5,))`` / ``Discrete(5)`` for both. Agents collide and push
each other.

Reward (individual): ``agent_0`` receives ``-d_agent``; ``adversary_0`` receives
``d_agent - d_adversary``, where ``d_agent`` is the good agent's distance to the goal landmark
and ``d_adversary`` the adversary's.

Metrics in ``infos[agent]["metrics"]``:

- ``agent_goal_distance``: ``d_agent`` in the current state (the closest good agent, as in the
  adversary's reward);
- ``adversary_goal_distance``: ``d_adversary`` in the current state;
- ``agent_goal_distance_mean`` / ``adversary_goal_distance_mean``: their means over the states
  after each step of the episode so far.
"""

from __future__ import annotations

from typing import Any, ClassVar

from mpe2 import simple_push_v3
from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.env import AECEnv

from ._base import MetricTracker, MPEMetricsEnv, positions
from .metrics import batch_of_one, push_metrics


class PushMetrics(MetricTracker):
    """Distances of the good agent and of the adversary to the goal landmark."""

    means: ClassVar[dict[str, str]] = {
        "agent_goal_distance": "agent_goal_distance_mean",
        "adversary_goal_distance": "adversary_goal_distance_mean",
    }

    def measure(self, world: Any) -> dict[str, float]:
        goal = world.agents[0].goal_a.state.p_pos
        good = [agent for agent in world.agents if not agent.adversary]
        adversaries = [agent for agent in world.agents if agent.adversary]
        return batch_of_one(push_metrics(positions(good)[None], positions(adversaries)[None], goal[None]))


class raw_env(MPEMetricsEnv):
    """Keep-away; see the module docstring.

    :param max_cycles: steps per episode (25 in the paper)
    :param continuous_actions: ``Box`` actions if ``True`` (default), else ``Discrete``
    :param render_mode: ``None`` or ``"rgb_array"`` (headless)
    :param mpe2_kwargs: any keyword of ``mpe2.simple_push_v3``
        (``dynamic_rescaling`` for rendering, ``benchmark_data``)
    """

    mpe2_parallel_env = staticmethod(simple_push_v3.parallel_env)
    tracker_class = PushMetrics
    env_name = "simple_push_v0"


parallel_env = raw_env


def env(**kwargs: Any) -> AECEnv:
    """The AEC form (PettingZoo's ``parallel_to_aec``); keywords as :class:`raw_env`."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["PushMetrics", "env", "parallel_env", "raw_env"]
