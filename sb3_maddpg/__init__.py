"""sb3-maddpg: MADDPG and independent DDPG as Stable-Baselines3 algorithms.

``import sb3_maddpg`` registers the environment ids; the algorithms (and torch) load on
first use, so ``sb3_maddpg.envs`` stays usable without them.
"""

from __future__ import annotations

import importlib
from typing import Any

import sb3_maddpg.envs  # noqa: F401  (registers the environment ids)
from sb3_maddpg.version import __version__

_LAZY = {
    "MADDPG": "sb3_maddpg.maddpg",
    "IDDPG": "sb3_maddpg.iddpg",
    "MATD3": "sb3_maddpg.matd3",
    "MultiAgentReplayBuffer": "sb3_maddpg.common.buffers",
    "make_vec_env": "sb3_maddpg.common.vec_env",
    # saving, checkpoints and resume (the algorithms' save and load use the same front)
    "ResumableCheckpointCallback": "sb3_maddpg.common.persistence",
    "learn_to": "sb3_maddpg.common.persistence",
    "resume": "sb3_maddpg.common.persistence",
    "register_safe_class": "sb3_maddpg.common.persistence",
    # the observation autoencoder and the PPO baseline, each in its own sub-package
    "LatentEncoder": "sb3_maddpg.autoencoder",
    "ObservationAutoencoder": "sb3_maddpg.autoencoder",
    "collect_observations": "sb3_maddpg.autoencoder",
    "train_autoencoder": "sb3_maddpg.autoencoder",
    "SharedPolicyAdapter": "sb3_maddpg.baselines",
    "make_supersuit_vec_env": "sb3_maddpg.baselines",
}

__all__ = [
    "IDDPG",
    "MADDPG",
    "MATD3",
    "LatentEncoder",
    "MultiAgentReplayBuffer",
    "ObservationAutoencoder",
    "ResumableCheckpointCallback",
    "SharedPolicyAdapter",
    "__version__",
    "collect_observations",
    "learn_to",
    "make_supersuit_vec_env",
    "make_vec_env",
    "register_safe_class",
    "resume",
    "train_autoencoder",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_maddpg' has no attribute {name!r}")
