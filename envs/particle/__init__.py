"""Vectorised particle physics with mpe2's equations of motion and action encoding, reusable by any scenario.

One physics: :class:`BatchedParticleWorld` steps ``n_envs`` worlds (the batched MPE), and
:class:`ParticleWorld` is its batch of one (the drawing envs).
"""

from sb3_maddpg.envs.particle.actions import (
    DEFAULT_SENSITIVITY,
    MOVE_DIM,
    MOVES,
    continuous_to_force,
    continuous_to_message,
    discrete_to_force,
    discrete_to_message,
    movement_action_space,
)
from sb3_maddpg.envs.particle.batch import BatchedParticleWorld
from sb3_maddpg.envs.particle.world import ParticleWorld

__all__ = [
    "DEFAULT_SENSITIVITY",
    "MOVES",
    "MOVE_DIM",
    "BatchedParticleWorld",
    "ParticleWorld",
    "continuous_to_force",
    "continuous_to_message",
    "discrete_to_force",
    "discrete_to_message",
    "movement_action_space",
]
