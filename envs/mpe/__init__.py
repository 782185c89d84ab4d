"""The six MPE scenarios of the MADDPG paper, from mpe2 (MIT), with the paper's defaults and task metrics.

Each ``simple_<name>_v0`` module exposes ``env`` (AEC), ``raw_env`` and ``parallel_env``. The
modules import mpe2 (and with it pygame-ce) only when loaded, so this package imports nothing.
"""

MODULES = (
    "simple_speaker_listener_v0",
    "simple_spread_v0",
    "simple_push_v0",
    "simple_adversary_v0",
    "simple_tag_v0",
    "simple_crypto_v0",
)

__all__ = ["MODULES"]
