"""SB3's ``VecEnv`` attribute access for :class:`~sb3_maddpg.common.vec_env.BatchedVecEnv`: the batch's own
attributes first, then each world env's, with indices checked the same way by every method."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices

from sb3_maddpg.common.validation import is_integer


class WorldAttributeAccess:
    """``get_attr``, ``set_attr``, ``env_method``, ``env_is_wrapped`` and ``seed`` of a VecEnv that steps
    ``self.batch`` (its ``worlds`` are the per-world env objects); put before ``VecEnv`` in the bases."""

    batch: Any
    num_envs: int

    def _world_indices(self, indices: VecEnvIndices) -> list[int]:
        """SB3's ``indices`` (``None``, an int or ints), each checked to name a world, the same for every method."""
        chosen = list(self._get_indices(indices))
        bad = [i for i in chosen if not (is_integer(i) and 0 <= i < self.num_envs)]
        if bad:
            raise IndexError(
                f"indices={indices!r}: {bad} name no world of this BatchedVecEnv, whose worlds are 0 to "
                f"{self.num_envs - 1}."
            )
        return [int(i) for i in chosen]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        worlds = self._world_indices(indices)
        if hasattr(self.batch, attr_name):
            return [getattr(self.batch, attr_name) for _ in worlds]
        return [getattr(self.batch.worlds[i], attr_name) for i in worlds]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the batch (what :meth:`get_attr` reads and every world's step uses); refuse one the
        batch does not have (its worlds' own objects are not what it steps), or some worlds only."""
        worlds = self._world_indices(indices)
        if not hasattr(self.batch, attr_name):
            raise AttributeError(
                f"set_attr({attr_name!r}): the {type(self.batch).__name__} this BatchedVecEnv steps has no attribute "
                f"{attr_name!r}, and its worlds' own objects are not what it steps. Make the env with that option "
                "(env_kwargs), or use SB3's make_vec_env for envs stepped one by one."
            )
        if sorted(worlds) != list(range(self.num_envs)):
            raise ValueError(
                f"set_attr({attr_name!r}, indices={indices!r}): the batch holds one {attr_name!r} for all its "
                f"{self.num_envs} worlds; set it for every world (indices=None)."
            )
        setattr(self.batch, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        worlds = [self.batch.worlds[i] for i in self._world_indices(indices)]
        return [getattr(world, method_name)(*method_args, **method_kwargs) for world in worlds]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        # Each info carries Monitor's "episode" record, so code that asks for a Monitor gets what it needs.
        return [issubclass(Monitor, wrapper_class) for _ in self._world_indices(indices)]

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """SB3's ``seed`` (world ``i`` gets ``seed + i`` at the next reset), refusing what that reset would refuse."""
        if seed is not None and not (is_integer(seed) and seed >= 0):
            raise ValueError(f"seed={seed!r} is not valid: None or an integer >= 0 (NumPy's generators refuse others).")
        return super().seed(seed)
