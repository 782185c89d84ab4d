"""Observation autoencoders (the rover paper's method): a feature in front of a policy, not part of the algorithms.

The networks and their files are in :mod:`~sb3_maddpg.autoencoder.networks`, the data from random
play and the training recipe in :mod:`~sb3_maddpg.autoencoder.training`.
"""

from sb3_maddpg.autoencoder.networks import DEFAULT_HIDDEN_DIMS, LatentEncoder, ObservationAutoencoder
from sb3_maddpg.autoencoder.training import collect_observations, evaluate_autoencoder, train_autoencoder

__all__ = [
    "DEFAULT_HIDDEN_DIMS",
    "LatentEncoder",
    "ObservationAutoencoder",
    "collect_observations",
    "evaluate_autoencoder",
    "train_autoencoder",
]
