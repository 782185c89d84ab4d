"""Covert communication (the MADDPG paper's task), built on mpe2's ``simple_crypto_v3``.

Agents and spaces: nobody moves; every agent only speaks, a 4-symbol channel:
``Box(0, 1, (4,))`` / ``Discrete(4)``.

- ``alice_0`` (speaker) observes the goal message (one-hot of 4, of which 2 are used) and the
  key (one-hot of 4): 8 values;
- ``bob_0`` (listener) observes the key and Alice's message: 8 values;
- ``eve_0`` (eavesdropper) observes Alice's message only: 4 values.

A message is the sender's communication vector: the raw action with continuous actions, the
one-hot of the chosen symbol with discrete ones. Alice's message of step ``t`` reaches Bob and
Eve in the observation after step ``t``, so their first step's messages are uninformed.

Reward (mpe2 ignores an all-zero message: its term is 0): Alice and Bob share
``-||m_bob - goal||**2 + ||m_eve - goal||**2``; Eve receives ``-||m_eve - goal||**2`` on her own.

Metrics in ``infos[agent]["metrics"]``:

- ``bob_correct`` / ``eve_correct``: 1.0 when the listener's current message decodes to the
  goal, else 0.0. A message decodes to the symbol of its strict maximum: it is correct when
  its entry at the goal's index is larger than every other entry (ties, an all-zero message
  included, decode to nothing). With discrete actions: the chosen symbol is the goal's.
- ``bob_accuracy`` / ``eve_accuracy``: the mean of ``bob_correct`` / ``eve_correct`` over the
  steps of the episode so far (the paper's reconstruction accuracy; the first step counts).
- ``bob_error`` / ``eve_error``: ``||m - goal||**2`` of the current message (the reward term,
  here also for an all-zero message).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from mpe2 import simple_crypto_v3
from pettingzoo.utils import parallel_to_aec
from pettingzoo.utils.env import AECEnv

from ._base import MetricTracker, MPEMetricsEnv
from .metrics import batch_of_one, crypto_metrics


class CryptoMetrics(MetricTracker):
    """Bob's and Eve's reconstruction of the goal message."""

    means: ClassVar[dict[str, str]] = {"bob_correct": "bob_accuracy", "eve_correct": "eve_accuracy"}

    def measure(self, world: Any) -> dict[str, float]:
        goal = np.asarray(world.agents[0].goal_a.color, dtype=np.float64)
        goal_index = int(np.argmax(goal))
        bob = next(agent for agent in world.agents if not agent.adversary and not agent.speaker)
        eve = next(agent for agent in world.agents if agent.adversary)
        return batch_of_one(
            crypto_metrics(
                np.asarray(bob.state.c, dtype=np.float64)[None],
                np.asarray(eve.state.c, dtype=np.float64)[None],
                goal[None],
                np.array([goal_index]),
            )
        )


class raw_env(MPEMetricsEnv):
    """Covert communication; see the module docstring.

    :param max_cycles: steps per episode (25 in the paper)
    :param continuous_actions: ``Box`` actions if ``True`` (default), else ``Discrete``
    :param render_mode: ``None`` or ``"rgb_array"`` (headless)
    :param mpe2_kwargs: any keyword of ``mpe2.simple_crypto_v3``
        (``dynamic_rescaling`` for rendering, ``benchmark_data``)
    """

    mpe2_parallel_env = staticmethod(simple_crypto_v3.parallel_env)
    tracker_class = CryptoMetrics
    env_name = "simple_crypto_v0"
    # Bob's success: his last message decodes to the goal.
    success_metric = "bob_correct"


parallel_env = raw_env


def env(**kwargs: Any) -> AECEnv:
    """The AEC form (PettingZoo's ``parallel_to_aec``); keywords as :class:`raw_env`."""
    return parallel_to_aec(parallel_env(**kwargs))


__all__ = ["CryptoMetrics", "env", "parallel_env", "raw_env"]
