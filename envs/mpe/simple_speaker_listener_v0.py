"""Cooperative communication (the MADDPG paper's speaker-listener task), built on mpe2's ``simple_speaker_listener_v4``.

Agents and spaces (continuous / discrete actions):

- ``speaker_0``: immobile; observes the target landmark's colour (3 values); says one of 3
  symbols: ``Box(0, 1, (3,))`` / ``Discrete(3)``.
- ``listener_0``: moves; observes its velocity, the three landmarks' relative positions and the
  speaker's message (11 values): ``Box(0, 1, (5,))`` / ``Discrete(5)`` (no-op, left, right,
  down, up).

Reward (shared): both agents receive ``-||p_listener - p_target||**2`` after every step.

Metrics in ``infos[agent]["metrics"]``:

- ``target_distance``: ``||p_listener - p_target||`` in the current state;
- ``target_distance_mean``: its mean over the states after each step of the episode so far;
- ``target_reached``: 1.0 when ``target_distance`` is below the target landmark's size (0.04):
  the listener's centre is on the landmark; else 0.0;
- ``target_touched``: 1.0 when the listener's disc touches the target's (``target_distance`` below
  the sum of their sizes, 0.075 + 0.04, the contact of the collision and touch metrics), else 0.0;
- ``target_touched_ever``: 1.0 once ``target_touched`` has been 1.0 after some step of the episode
  so far (the listener got to the target, whether or not it stayed), else 0.0;
- ``target_nearest``: 1.0 when the target is the landmark nearest the listener, else 0.0: the
  listener went the way the message said (a third of the episodes, about, for a listener that
  ignores it).

The paper does not define its "reaches target"; on the last step ``target_reached`` and
``target_touched`` are the strict and the contact reading of its success, and
``target_touched_ever`` the reading "got there at some point".
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from mpe2 import simple_speaker_listener_v4
from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.env import AECEnv

from ._base import MetricTracker, MPEMetricsEnv, positions, sizes
from .metrics import batch_of_one, speaker_listener_metrics


class SpeakerListenerMetrics(MetricTracker):
    """Distance of the listener to the target landmark, whether it is on it, touches it, or is nearest it."""

    means: ClassVar[dict[str, str]] = {"target_distance": "target_distance_mean"}
    maxima: ClassVar[dict[str, str]] = {"target_touched": "target_touched_ever"}

    def measure(self, world: Any) -> dict[str, float]:
        speaker = world.agents[0]
        # mpe2 stores the task on the speaker: goal_a is the listener, goal_b the target landmark.
        listener, target = speaker.goal_a, speaker.goal_b
        target_index = next(i for i, landmark in enumerate(world.landmarks) if landmark is target)
        return batch_of_one(
            speaker_listener_metrics(
                positions([listener]),
                listener.size,
                positions(world.landmarks)[None],
                sizes(world.landmarks),
                np.array([target_index]),
            )
        )


class raw_env(MPEMetricsEnv):
    """Cooperative communication; see the module docstring.

    :param max_cycles: steps per episode (25 in the paper)
    :param continuous_actions: ``Box`` actions if ``True`` (default), else ``Discrete``
    :param render_mode: ``None`` or ``"rgb_array"`` (headless)
    :param mpe2_kwargs: any keyword of ``mpe2.simple_speaker_listener_v4``
        (``dynamic_rescaling`` for rendering, ``benchmark_data``)
    """

    mpe2_parallel_env = staticmethod(simple_speaker_listener_v4.parallel_env)
    tracker_class = SpeakerListenerMetrics
    env_name = "simple_speaker_listener_v0"
    # The paper's "reaches the target": the contact reading, the one docs/results.rst compares.
    success_metric = "target_touched"


parallel_env = raw_env


def env(**kwargs: Any) -> AECEnv:
    """The AEC form (PettingZoo's ``parallel_to_aec``); keywords as :class:`raw_env`."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["SpeakerListenerMetrics", "env", "parallel_env", "raw_env"]
