"""What rebuilds an env's state at a checkpoint: the episode so far (:class:`EpisodeRecorder`).

An env of this package steps as a function of its actions and of its own NumPy generators. So
the generators' states before the current episode's reset, and the actions since, rebuild the env
exactly: a resumed run resets the env to those generator states and replays the actions
(:mod:`sb3_maddpg.common.persistence.checkpoints` saves and reads the records).
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from sb3_maddpg.common.persistence.plain import from_plain, to_plain
from sb3_maddpg.common.vec_env import BatchedVecEnv


# -- env state: the episode so far ------------------------------------------------------------------
def _generators(root: Any, max_depth: int = 8) -> dict[str, Any]:
    """Every NumPy generator reachable from ``root`` through attributes, lists and dicts, by path."""
    found: dict[str, Any] = {}
    seen: set[int] = set()

    def visit(value: Any, path: str, depth: int) -> None:
        if isinstance(value, (np.random.Generator, np.random.RandomState)):
            found.setdefault(path, value)
            return
        if depth > max_depth or id(value) in seen or isinstance(value, (np.ndarray, th.Tensor, th.nn.Module, type)):
            return
        if isinstance(value, (str, bytes, int, float, bool)) or value is None:
            return
        seen.add(id(value))
        if isinstance(value, dict):
            items = [(f"{path}[{key!r}]", item) for key, item in value.items() if isinstance(key, (str, int))]
        elif isinstance(value, (list, tuple)):
            items = [(f"{path}[{i}]", item) for i, item in enumerate(value)]
        elif hasattr(value, "__dict__"):
            items = [(f"{path}.{name}", item) for name, item in vars(value).items()]
        else:
            return
        for item_path, item in items:
            visit(item, item_path, depth + 1)

    visit(root, "env", 0)
    return found


def generator_state(generator: Any) -> Any:
    if isinstance(generator, np.random.Generator):
        return generator.bit_generator.state
    return generator.get_state(legacy=False)


def set_generator_state(generator: Any, state: Any) -> None:
    if isinstance(generator, np.random.Generator):
        generator.bit_generator.state = state
    else:
        generator.set_state(state)


class EpisodeRecorder(gym.Wrapper):
    """Records what rebuilds the env's state: its generators' states before the last reset, that
    reset's seed, and the actions since. :meth:`replay_episode` replays them on a fresh env.

    :class:`ResumableCheckpointCallback` and :func:`resume` add it to the envs of a
    ``DummyVecEnv`` themselves; with a ``SubprocVecEnv`` pass ``wrapper_class=EpisodeRecorder``
    to ``make_vec_env`` (else a resumed env starts a new episode, and the run is not exact).

    :param env: the env
    :param seed: the seed of the reset that began the current episode (when the recorder is added
        after it)
    :param max_actions: stop recording an episode longer than this (an env without a time limit):
        it is then not replayed, and a run resumed in it is not exact
    """

    def __init__(self, env: gym.Env, seed: int | None = None, max_actions: int = 100_000) -> None:
        super().__init__(env)
        self.max_actions = max_actions
        self.record: dict[str, Any] = {"seed": seed, "generators": None, "actions": []}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        generators = {path: generator_state(g) for path, g in _generators(self.env).items()}
        self.record = {"seed": seed, "options": options, "generators": generators, "actions": []}
        return self.env.reset(seed=seed, options=options)

    def step(self, action: Any):
        actions = self.record["actions"]
        if actions is not None:
            actions.append(np.array(action, copy=True))
            if len(actions) > self.max_actions:
                self.record["actions"] = None
        return self.env.step(action)

    def episode_record(self) -> dict[str, Any]:
        """The record in plain data (see :mod:`~sb3_maddpg.common.persistence.plain`)."""
        return to_plain(self.record)

    def replay_episode(self, record: dict[str, Any]) -> tuple[np.ndarray, bool]:
        """Rebuild the recorded episode's state: reset as recorded, then take its actions.

        :param record: an :meth:`episode_record`
        :return: the observation reached, and whether it was replayed: a record that cannot be
            (an unseeded episode that began before the recorder was added, or one too long to
            record) gives a fresh episode instead
        """
        record = from_plain(record)
        if (record["seed"] is None and record["generators"] is None) or record["actions"] is None:
            return self.reset()[0], False
        self.env.reset(seed=0 if record["seed"] is None else record["seed"])  # creates the generators
        generators = _generators(self.env)
        for path, state in (record["generators"] or {}).items():
            if path in generators:
                set_generator_state(generators[path], state)
        obs, _ = self.reset(seed=record["seed"], options=record.get("options"))
        for action in record["actions"]:
            obs, *_ = self.step(action)
        return obs, True


def base_vec_env(env: VecEnv) -> VecEnv:
    while isinstance(env, VecEnvWrapper):
        env = env.venv
    return env


def add_episode_recorders(model: BaseAlgorithm) -> bool:
    """Make every env of ``model`` record its episode (see :class:`EpisodeRecorder`).

    A ``DummyVecEnv``'s envs are wrapped in place; the current episode of each is the one its
    seeded reset began (SB3 seeds env ``i`` with ``seed + i``). A ``BatchedVecEnv`` needs none: a
    checkpoint holds its state itself (:mod:`~sb3_maddpg.common.persistence.batch_state`). Other VecEnvs must
    have been made with the recorder.

    :return: whether every env's state can be rebuilt at a checkpoint
    """
    venv = base_vec_env(model.get_env())
    if isinstance(venv, BatchedVecEnv):
        return True
    if isinstance(venv, DummyVecEnv):
        for i, env in enumerate(venv.envs):
            if not _find_recorder(env):
                venv.envs[i] = EpisodeRecorder(env, None if model.seed is None else model.seed + i)
        return True
    return all(venv.env_is_wrapped(EpisodeRecorder))


def start_new_episodes(model: BaseAlgorithm, why: str, stacklevel: int = 4) -> None:
    """Warn that the resumed envs start new episodes (``why``: what could not be rebuilt), and let SB3 reset them.

    :param model: the resumed model
    :param why: the reason, a sentence without its full stop
    :param stacklevel: ``warnings.warn``'s (the default points at the caller of ``resume``)
    """
    warnings.warn(
        f"{why}: the resumed envs start new episodes, and the run is not bit-identical.", stacklevel=stacklevel
    )
    model._last_obs = None  # SB3 resets the env in learn()


def expected_obs(model: BaseAlgorithm) -> np.ndarray:
    """The model's last observation as the env showed it (before ``VecNormalize``)."""
    return model._last_original_obs if model.get_vec_normalize_env() is not None else model._last_obs


def show_last_obs(model: BaseAlgorithm, i: int, obs: np.ndarray) -> None:
    """Make env ``i``'s observation ``obs`` the model's last one (the env could not be brought back exactly).

    :param model: the resumed model
    :param i: the env's index
    :param obs: what the env shows
    """
    vec_normalize = model.get_vec_normalize_env()
    expected_obs(model)[i] = obs
    if vec_normalize is not None:
        model._last_obs[i] = vec_normalize.normalize_obs(obs)


def _find_recorder(env: gym.Env) -> EpisodeRecorder | None:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, EpisodeRecorder):
            return env
        env = env.env
    return None
