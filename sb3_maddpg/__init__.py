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
}

__all__ = ["IDDPG", "MADDPG", "MATD3", "MultiAgentReplayBuffer", "__version__", "make_vec_env"]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_maddpg' has no attribute {name!r}")
