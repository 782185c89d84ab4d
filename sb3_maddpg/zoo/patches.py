"""What rl-zoo3's experiment manager does differently for this package, where rl-zoo3 has no hook for it.

- :func:`use_batched_envs_in_rl_zoo3`: the YAML's ``n_envs: 16`` gets one
  :class:`~sb3_maddpg.common.vec_env.BatchedVecEnv` where the env id has a batched form
  (``ExperimentManager.create_envs``);
- :func:`read_package_schedules_in_rl_zoo3`: ``learning_rate: lin_1e-3_1e-4`` (from 1e-3 to 1e-4,
  :func:`~sb3_maddpg.common.schedules.make_schedule`) reaches this package's algorithms, which read it,
  where rl-zoo3 splits a schedule string once (``lin_<start>``: down to 0) and fails on more
  (``ExperimentManager._preprocess_schedules``).

:func:`~sb3_maddpg.zoo.registration.register` applies both, so rl-zoo3's own ``train()`` and
``ExperimentManager`` read the packaged YAML entries as ``sb3-maddpg train`` does.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Collection
from typing import Any

from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

# The module, not its names: the call is looked up when rl-zoo3 makes the envs.
from sb3_maddpg.common import vec_env


def _zoo_make_vec_env(
    env_id: str, sb3_make: Callable[..., VecEnv], batch_one: bool, env_fn: Any, **kwargs: Any
) -> VecEnv:
    """rl-zoo3's ``make_vec_env(make_env, ...)`` call, answered with the batched form where there is one.

    One env stays SB3's single env: the batch gains nothing there, and a one-env command-line run
    keeps the bits it had before batched envs existed (and resumes bit-identically, see
    :class:`~sb3_maddpg.common.persistence.episodes.EpisodeRecorder`). Only ``batch_one`` (the evaluation env
    of a batched training run, which SB3's ``EvalCallback`` wants of the same type) batches one world.
    """
    batchable = (
        (kwargs.get("n_envs", 1) > 1 or batch_one)
        and kwargs.get("wrapper_class") is None
        and kwargs.get("vec_env_cls") in (None, DummyVecEnv)
    )
    if batchable and vec_env.batched_env_factory(env_id, kwargs.get("env_kwargs")) is not None:
        return vec_env.make_vec_env(env_id, **kwargs)
    return sb3_make(env_fn, **kwargs)


def use_batched_envs_in_rl_zoo3() -> None:
    """Make rl-zoo3's ``ExperimentManager.create_envs`` build batched envs for the ids that have them. Idempotent.

    rl-zoo3 calls SB3's ``make_vec_env`` with a closure over the env's spec; during ``create_envs``
    that call goes to :func:`~sb3_maddpg.common.vec_env.make_vec_env` with the experiment's env id
    and the same arguments (``n_envs`` from the YAML, ``seed``, ``env_kwargs``, ``monitor_dir``,
    ``wrapper_class``, ``vec_env_cls``, ``monitor_kwargs``), which falls back to SB3's call for
    what the batch cannot do.
    """
    import rl_zoo3.exp_manager as exp_manager

    manager = exp_manager.ExperimentManager
    if getattr(manager.create_envs, "batched_envs", False):
        return
    original = manager.create_envs

    @functools.wraps(original)
    def create_envs(self: Any, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        sb3_make = exp_manager.make_vec_env
        batch_one = eval_env and self.n_envs > 1
        exp_manager.make_vec_env = functools.partial(_zoo_make_vec_env, self.env_name.gym_id, sb3_make, batch_one)
        try:
            return original(self, n_envs, eval_env=eval_env, no_log=no_log)
        finally:
            exp_manager.make_vec_env = sb3_make

    create_envs.batched_envs = True  # type: ignore[attr-defined]
    manager.create_envs = create_envs


def read_package_schedules_in_rl_zoo3(algos: Collection[str]) -> None:
    """Pass ``learning_rate: lin_<start>_<end>[_<fraction>]`` of the ``algos`` through rl-zoo3's schedule parsing
    unchanged (the algorithm reads it); every other schedule as rl-zoo3 reads it. Idempotent.

    :param algos: rl-zoo3 names of the algorithms that read such strings themselves
    """
    import rl_zoo3.exp_manager as exp_manager

    manager = exp_manager.ExperimentManager
    if getattr(manager._preprocess_schedules, "package_schedules", False):
        return
    original = manager._preprocess_schedules  # a static method of rl-zoo3's; this one reads the manager's algo
    package_algos = frozenset(algos)

    @functools.wraps(original)
    def preprocess_schedules(self: Any, hyperparams: dict[str, Any]) -> dict[str, Any]:
        rate = hyperparams.get("learning_rate")
        if self.algo in package_algos and isinstance(rate, str) and rate.count("_") > 1:
            others = {key: value for key, value in hyperparams.items() if key != "learning_rate"}
            return {**original(others), "learning_rate": rate}
        return original(hyperparams)

    preprocess_schedules.package_schedules = True  # type: ignore[attr-defined]
    manager._preprocess_schedules = preprocess_schedules
