"""Every environment id of the package, registered with Gymnasium and PettingZoo.

Each id maps to a PettingZoo parallel-env factory. ``gymnasium.make(id)`` wraps it in the
:class:`~sb3_maddpg.envs.joint_env.JointEnv` adapter; ``pettingzoo.make("parallel", id)``
returns the parallel env itself. Keyword arguments reach the env factory, for example
``gymnasium.make("sb3_maddpg/SimpleSpread-v0", continuous_actions=False, N=6)``.
"""

from __future__ import annotations

import multiprocessing
import multiprocessing.forkserver
from typing import Any

import gymnasium
import pettingzoo

NAMESPACE = "sb3_maddpg"
_ENVS = "sb3_maddpg.envs"

#: env name -> (parallel-env factory, default keyword arguments)
ENV_TABLE: dict[str, tuple[str, dict[str, Any]]] = {
    # The MPE scenarios of the MADDPG paper (mpe2), 25-step episodes as in the paper.
    "SimpleSpeakerListener-v0": (f"{_ENVS}.mpe.simple_speaker_listener_v0:parallel_env", {}),
    "SimpleSpread-v0": (f"{_ENVS}.mpe.simple_spread_v0:parallel_env", {}),
    "SimplePush-v0": (f"{_ENVS}.mpe.simple_push_v0:parallel_env", {}),
    "SimpleAdversary-v0": (f"{_ENVS}.mpe.simple_adversary_v0:parallel_env", {}),
    "SimpleTag-v0": (f"{_ENVS}.mpe.simple_tag_v0:parallel_env", {}),
    "SimpleCrypto-v0": (f"{_ENVS}.mpe.simple_crypto_v0:parallel_env", {}),
    # Collaborative drawing on digit contours.
    "ImageTracing-v0": (f"{_ENVS}.drawing.image_drawing_v0:parallel_env", {"mode": "trace"}),
    "ImageFilling-v0": (f"{_ENVS}.drawing.image_drawing_v0:parallel_env", {"mode": "fill"}),
    # PressurePlate, upstream layouts and the PressurePlate report's timed-plate variant.
    "PressurePlate-linear-4p-v0": (f"{_ENVS}.pressureplate.pressureplate_v0:parallel_env", {"layout": "linear-4p"}),
    "PressurePlate-linear-5p-v0": (f"{_ENVS}.pressureplate.pressureplate_v0:parallel_env", {"layout": "linear-5p"}),
    "PressurePlate-linear-6p-v0": (f"{_ENVS}.pressureplate.pressureplate_v0:parallel_env", {"layout": "linear-6p"}),
    "PressurePlateTimed-v0": (f"{_ENVS}.pressureplate.pressureplate_timed_v0:parallel_env", {}),
    # The tightly coupled rover domain.
    "RoverDomain-v0": (f"{_ENVS}.rover.rover_domain_v0:parallel_env", {}),
}

#: env name -> (batched-env factory, default keyword arguments): the envs that can step ``n_envs`` worlds in
#: the same numpy calls. ``sb3_maddpg.make_vec_env`` uses these, SB3's ``make_vec_env`` for the others.
BATCHED_ENV_TABLE: dict[str, tuple[str, dict[str, Any]]] = {
    "RoverDomain-v0": (f"{_ENVS}.rover.rover_domain_v0:batched_env", {}),
    # The MPE scenarios on the batched particle world (equal to mpe2's: tests/envs/test_mpe_batched.py).
    "SimpleSpeakerListener-v0": (f"{_ENVS}.mpe.batched:SimpleSpeakerListenerBatch", {}),
    "SimpleSpread-v0": (f"{_ENVS}.mpe.batched:SimpleSpreadBatch", {}),
    "SimplePush-v0": (f"{_ENVS}.mpe.batched:SimplePushBatch", {}),
    "SimpleAdversary-v0": (f"{_ENVS}.mpe.batched:SimpleAdversaryBatch", {}),
    "SimpleTag-v0": (f"{_ENVS}.mpe.batched:SimpleTagBatch", {}),
    "SimpleCrypto-v0": (f"{_ENVS}.mpe.batched:SimpleCryptoBatch", {}),
}


def env_ids() -> list[str]:
    """All registered ids, ``sb3_maddpg/<Name>-v0``."""
    return [f"{NAMESPACE}/{name}" for name in ENV_TABLE]


def _preload_in_forkserver() -> None:
    """Make the ids known in SubprocVecEnv workers.

    SB3's SubprocVecEnv starts its workers from Python's forkserver, which imports only the
    main script: from a notebook, pytest or any main that is not a file, ``gym.make`` in the
    worker would not find the ``sb3_maddpg`` namespace. Adding this package to the
    forkserver's preload list (keeping what was there) registers the ids in every worker.
    """
    preload = list(getattr(multiprocessing.forkserver._forkserver, "_preload_modules", ["__main__"]))
    if __name__ not in preload:
        multiprocessing.set_forkserver_preload([*preload, __name__])


def register_envs() -> None:
    """Register every id with Gymnasium and (PettingZoo >= 1.28) PettingZoo. Idempotent."""
    _preload_in_forkserver()
    for name, (factory, defaults) in ENV_TABLE.items():
        env_id = f"{NAMESPACE}/{name}"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                env_id,
                entry_point=f"{_ENVS}.joint_env:make_joint_env",
                kwargs={"parallel_env_fn": factory, **defaults},
                # The parallel envs truncate themselves (max_cycles); a second TimeLimit would clash.
                max_episode_steps=None,
                disable_env_checker=True,
            )
        if hasattr(pettingzoo, "register") and env_id not in getattr(pettingzoo, "parallel_registry", {}):
            pettingzoo.register("parallel", env_id, entry_point=factory, kwargs=dict(defaults))
