"""SB3 ``VecEnv`` over a batched multi-agent env, and ``make_vec_env`` that picks it where one exists.

A *batched* env steps ``n_envs`` worlds in the same numpy calls (for example
:class:`~sb3_maddpg.envs.rover.batch.RoverDomainBatch`). It offers ``n_envs``, ``agent_spec``,
the joint ``observation_space`` / ``action_space``, ``worlds`` (one env per world), and:

- ``reset(seeds, options, worlds) -> observations (n_envs, N, obs_dim)``;
- ``step(actions) -> observations, rewards (n_envs, N), terminations, truncations (n_envs, N), metrics``;
- ``state() -> (n_envs, state_dim)`` when ``agent_spec.state_dim`` is set, and ``render(index)``.

:class:`BatchedVecEnv` gives SB3 what :class:`~sb3_maddpg.envs.JointEnv` behind a ``Monitor`` and a
``DummyVecEnv`` would: the scalar team reward, automatic resets with ``terminal_observation``, and
in each ``info`` the per-agent rewards, terminations, truncations, metrics, global states, and at
an episode's end ``agent_episode_returns``, ``is_success`` (where the env names a success metric) and
Monitor's ``episode`` record.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from sb3_maddpg.envs.joint_env import TEAM_REWARDS, load_entry_point, success_of
from sb3_maddpg.envs.registration import BATCHED_ENV_TABLE, NAMESPACE


class BatchedVecEnv(VecEnv):
    """SB3's ``VecEnv`` interface over a batched multi-agent env (see the module docstring).

    :param batch: the batched env
    :param team_reward: ``"mean"`` (default) or ``"sum"`` of the agents' rewards, the scalar reward SB3 sees
    """

    def __init__(self, batch: Any, team_reward: str = "mean") -> None:
        if team_reward not in TEAM_REWARDS:
            raise ValueError(f"team_reward must be one of {TEAM_REWARDS}, got {team_reward!r}.")
        self.batch, self.team_reward = batch, team_reward
        super().__init__(batch.n_envs, batch.observation_space, batch.action_space)
        self.agent_spec = batch.agent_spec
        self.render_mode = batch.render_mode
        self.metadata = batch.metadata
        self._has_state = self.agent_spec.state_dim is not None
        # The batch's own, else its worlds' (the single envs): the metric behind info["is_success"].
        self.success_metric = getattr(batch, "success_metric", None) or getattr(batch.worlds[0], "success_metric", None)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros((self.num_envs, self.agent_spec.n_agents))
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._starts = np.full(self.num_envs, time.time())
        self._state: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        observations = self.batch.reset(seeds=self._seeds, options=self._options)
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._starts[:] = time.time()
        self._state = self.batch.state() if self._has_state else None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._store_reset_infos(range(self.num_envs))
        return observations

    def _store_reset_infos(self, worlds: Sequence[int]) -> None:
        """Keep what ``JointEnv.reset`` returns as ``info`` for the worlds just reset (after ``self._state``)."""
        metrics = self.batch.metrics()
        for i in worlds:
            info: dict[str, Any] = {"metrics": {key: float(values[i]) for key, values in metrics.items()}}
            if self._state is not None:
                info["state"] = self._state[i].copy()
            self.reset_infos[i] = info

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        observations, agent_rewards, terminations, truncations, metrics = self.batch.step(self._actions)
        agent_rewards = agent_rewards.astype(np.float32)
        team = agent_rewards.sum(axis=1) if self.team_reward == "sum" else agent_rewards.mean(axis=1)
        if not np.isfinite(team).all():
            world, agent = np.argwhere(~np.isfinite(agent_rewards))[0]
            raise ValueError(
                f"The env returned a NaN or inf reward for agent {self.agent_spec.names[agent]!r} in world {world}: "
                "fix the env's reward function."
            )
        terminated = terminations.all(axis=1)
        dones = terminations.any(axis=1) | truncations.any(axis=1)
        self._returns += agent_rewards
        self._lengths += 1
        next_state = self.batch.state() if self._has_state else None
        infos: list[dict[str, Any]] = []
        for i in range(self.num_envs):
            info: dict[str, Any] = {
                "agent_rewards": agent_rewards[i],
                "agent_terminations": terminations[i],
                "agent_truncations": truncations[i],
                "metrics": {key: float(values[i]) for key, values in metrics.items()},
                "TimeLimit.truncated": bool(dones[i] and not terminated[i]),
            }
            if next_state is not None:
                info["state"], info["next_state"] = self._state[i], next_state[i]
            infos.append(info)
        ended = np.flatnonzero(dones)
        if len(ended):
            now = time.time()
            for i in ended:
                info = infos[i]
                returns = self._returns[i].astype(np.float32)
                team_return = returns.sum() if self.team_reward == "sum" else returns.mean()
                info["agent_episode_returns"] = returns
                info["episode"] = {
                    "r": float(team_return),
                    "l": int(self._lengths[i]),
                    "t": round(now - self._starts[i], 6),
                }
                info["terminal_observation"] = observations[i].copy()
                if self.success_metric is not None:
                    info["is_success"] = success_of(info["metrics"], self.success_metric)
            # The batch returns new observation arrays every step: the ended rows can be overwritten.
            observations[dones] = self.batch.reset(worlds=dones)[dones]
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
            self._starts[dones] = now
            if next_state is not None:
                next_state = self.batch.state()  # the new episodes' first states
        self._state = next_state
        if len(ended):
            self._store_reset_infos(ended)
        return observations, team, dones, infos

    def close(self) -> None:
        self.batch.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.batch.render(i) for i in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return self.batch.render(0)

    # -- per-world attribute access: the batch's own attributes first, then each world env's -------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if hasattr(self.batch, attr_name):
            return [getattr(self.batch, attr_name) for _ in self._get_indices(indices)]
        return [getattr(self.batch.worlds[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i in self._get_indices(indices):
            setattr(self.batch.worlds[i], attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return [
            getattr(self.batch.worlds[i], method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        # Each info carries Monitor's "episode" record, so code that asks for a Monitor gets what it needs.
        return [issubclass(Monitor, wrapper_class) for _ in self._get_indices(indices)]


def make_vec_env(
    env_id: str,
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    team_reward: str = "mean",
) -> VecEnv:
    """``n_envs`` copies of a registered env: its batched form where it has one, else SB3's ``make_vec_env``.

    :param env_id: a registered id, such as ``"sb3_maddpg/RoverDomain-v0"``
    :param n_envs: number of worlds
    :param seed: world ``i`` is seeded with ``seed + i`` (as in SB3's ``make_vec_env``)
    :param env_kwargs: keywords of the env
    :param team_reward: ``"mean"`` or ``"sum"`` of the agents' rewards
    :return: a ``VecEnv`` whose worlds are the env of ``gymnasium.make(env_id, **env_kwargs)``
    """
    env_kwargs = dict(env_kwargs or {})
    name = env_id.removeprefix(f"{NAMESPACE}/")
    if env_id.startswith(f"{NAMESPACE}/") and name in BATCHED_ENV_TABLE:
        factory, defaults = BATCHED_ENV_TABLE[name]
        batch = load_entry_point(factory)(n_envs=n_envs, **{**defaults, **env_kwargs})
        vec_env = BatchedVecEnv(batch, team_reward=team_reward)
        if seed is not None:
            vec_env.seed(seed)
        return vec_env
    return sb3_make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs={**env_kwargs, "team_reward": team_reward})
