"""Predator-prey (the MADDPG paper's task), built on mpe2's ``simple_tag_v3``.

Agents and spaces (defaults: 3 predators, 1 prey, 2 obstacles):

- ``adversary_0 .. adversary_{k-1}`` (predators: radius 0.075, slower) and ``agent_0 ..``
  (prey: radius 0.05, faster) observe their velocity, their position, the obstacles' and the
  other agents' relative positions, and the prey's velocities: 16 values for a predator and
  14 for the prey with the defaults.

Actions ``Box(0, 1, (5,))`` / ``Discrete(5)`` for every agent.

Reward: every predator receives ``+10`` for each (prey, predator) pair in contact (the
predators share this sum); each prey receives ``-10`` per predator touching it, minus a
boundary penalty per axis: 0 below ``|x| = 0.9``, ``10 (|x| - 0.9)`` up to 1, then
``min(exp(2|x| - 2), 10)``.

Metrics in ``infos[agent]["metrics"]``:

- ``touches_step``: (prey, predator) pairs in contact in the current state (centre distance
  below the sum of the radii);
- ``touches``: the sum of ``touches_step`` over the steps of the episode so far (the paper's
  predator-prey "touches per episode" on the last step).
"""

from __future__ import annotations

from typing import Any, ClassVar

from mpe2 import simple_tag_v3
from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.env import AECEnv

from ._base import MetricTracker, MPEMetricsEnv, count_option, positions, sizes
from .metrics import batch_of_one, contacts_between, tag_metrics


class TagMetrics(MetricTracker):
    """Predator-prey contacts."""

    totals: ClassVar[dict[str, str]] = {"touches_step": "touches"}

    def measure(self, world: Any) -> dict[str, float]:
        prey = [agent for agent in world.agents if not agent.adversary]
        predators = [agent for agent in world.agents if agent.adversary]
        touches = contacts_between(positions(prey)[None], sizes(prey), positions(predators)[None], sizes(predators))
        return batch_of_one(tag_metrics(touches))


class raw_env(MPEMetricsEnv):
    """Predator-prey; see the module docstring.

    :param num_good: number of prey
    :param num_adversaries: number of predators
    :param num_obstacles: number of obstacles
    :param max_cycles: steps per episode (25 in the paper)
    :param continuous_actions: ``Box`` actions if ``True`` (default), else ``Discrete``
    :param render_mode: ``None`` or ``"rgb_array"`` (headless)
    :param mpe2_kwargs: any further keyword of ``mpe2.simple_tag_v3`` (``dynamic_rescaling``,
        ``benchmark_data``, ``curriculum``, ``terminate_on_success``, ``num_agent_neighbors``,
        ``num_landmark_neighbors``)
    """

    mpe2_parallel_env = staticmethod(simple_tag_v3.parallel_env)
    tracker_class = TagMetrics
    env_name = "simple_tag_v0"

    def __init__(
        self,
        num_good: int = 1,
        num_adversaries: int = 3,
        num_obstacles: int = 2,
        max_cycles: int = 25,
        continuous_actions: bool = True,
        render_mode: str | None = None,
        **mpe2_kwargs: Any,
    ) -> None:
        num_good, num_adversaries = count_option("num_good", num_good), count_option("num_adversaries", num_adversaries)
        num_obstacles = count_option("num_obstacles", num_obstacles, 0)
        super().__init__(
            max_cycles=max_cycles,
            continuous_actions=continuous_actions,
            render_mode=render_mode,
            num_good=int(num_good),
            num_adversaries=int(num_adversaries),
            num_obstacles=int(num_obstacles),
            **mpe2_kwargs,
        )


parallel_env = raw_env


def env(**kwargs: Any) -> AECEnv:
    """The AEC form (PettingZoo's ``parallel_to_aec``); keywords as :class:`raw_env`."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["TagMetrics", "env", "parallel_env", "raw_env"]
