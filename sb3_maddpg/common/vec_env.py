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
Monitor's ``episode`` record (and its CSV row, when ``monitor_file`` is set: Monitor's work is done
here once, with no ``Monitor`` per world).
"""

from __future__ import annotations

import functools
import os
import time
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
from stable_baselines3.common.monitor import ResultsWriter
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_maddpg.common.buffers import BatchedInfos
from sb3_maddpg.common.vec_env_access import WorldAttributeAccess
from sb3_maddpg.envs.joint_agents import scalar_agents, team_indices, team_return_infos
from sb3_maddpg.envs.joint_env import TEAM_REWARDS, load_entry_point, success_of
from sb3_maddpg.envs.registration import BATCHED_ENV_TABLE, NAMESPACE


class BatchedVecEnv(WorldAttributeAccess, VecEnv):
    """SB3's ``VecEnv`` interface over a batched multi-agent env (see the module docstring).

    :param batch: the batched env
    :param team_reward: ``"mean"`` (default) or ``"sum"`` of the agents' rewards, the scalar reward SB3 sees
    :param monitor_file: where to write Monitor's CSV of every world's episodes (SB3's ``Monitor``
        naming: ``.monitor.csv`` is appended); ``None`` writes none
    :param info_keywords: info keys to copy into each episode record (Monitor's ``info_keywords``)
    :param made_with: the id and keywords :func:`make_vec_env` made it with (a checkpoint's env state applies
        to such an env only)
    :param reward_team: the one team whose agents' rewards make the scalar reward, as ``JointEnv``'s
        ``reward_team`` (competing teams); ``None``: every agent's
    """

    def __init__(
        self,
        batch: Any,
        team_reward: str = "mean",
        monitor_file: str | None = None,
        info_keywords: tuple[str, ...] = (),
        made_with: dict[str, Any] | None = None,
        reward_team: str | None = None,
    ) -> None:
        if team_reward not in TEAM_REWARDS:
            raise ValueError(f"team_reward must be one of {TEAM_REWARDS}, got {team_reward!r}.")
        self.batch, self.team_reward = batch, team_reward
        super().__init__(batch.n_envs, batch.observation_space, batch.action_space)
        self.agent_spec = batch.agent_spec
        self.reward_team = reward_team
        self._scalar_agents = scalar_agents(self.agent_spec.teams, reward_team)
        self._team_indices = team_indices(self.agent_spec.teams)
        self.render_mode = batch.render_mode
        self.metadata = batch.metadata
        self._has_state = self.agent_spec.state_dim is not None
        # The batch's own, else its worlds' (the single envs): the metric behind info["is_success"].
        self.success_metric = getattr(batch, "success_metric", None) or getattr(batch.worlds[0], "success_metric", None)
        self._actions: np.ndarray | None = None
        self._returns = np.zeros((self.num_envs, self.agent_spec.n_agents))
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)
        self._state: np.ndarray | None = None
        # As Monitor: an episode's "t" is the time since the monitor started.
        self._t_start = time.time()
        self.info_keywords = tuple(info_keywords)
        self._results_writer: ResultsWriter | None = None
        #: The id and keywords ``make_vec_env`` made it with: a checkpoint's env state applies to such an env only.
        self.made_with = made_with
        if monitor_file is not None:
            header = {"t_start": self._t_start, "env_id": str(batch.metadata.get("name"))}
            self._results_writer = ResultsWriter(monitor_file, header=header, extra_keys=self.info_keywords)

    def reset(self) -> np.ndarray:
        observations = self.batch.reset(seeds=self._seeds, options=self._options)
        self._reset_seeds()
        self._reset_options()
        self._returns[:] = 0.0
        self._lengths[:] = 0
        self._state = self.batch.state() if self._has_state else None
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._store_reset_infos(range(self.num_envs))
        return observations

    def _metric_dicts(self, metrics: dict[str, np.ndarray], worlds: Any = None) -> list[dict[str, float]]:
        """One ``{name: float}`` per world (or per world of ``worlds``), converted in one ``tolist``."""
        keys = list(metrics)
        if not keys:
            return [{} for _ in range(self.num_envs if worlds is None else len(worlds))]
        table = np.stack([np.asarray(metrics[key], dtype=np.float64) for key in keys], axis=1)
        if worlds is not None:
            table = table[np.asarray(list(worlds), dtype=np.intp)]
        return [dict(zip(keys, row, strict=True)) for row in table.tolist()]

    def _store_reset_infos(self, worlds: Sequence[int]) -> None:
        """Keep what ``JointEnv.reset`` returns as ``info`` for the worlds just reset (after ``self._state``)."""
        for i, metrics in zip(worlds, self._metric_dicts(self.batch.metrics(), worlds), strict=True):
            info: dict[str, Any] = {"metrics": metrics}
            if self._state is not None:
                info["state"] = self._state[i].copy()
            self.reset_infos[i] = info

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        observations, agent_rewards, terminations, truncations, metrics = self.batch.step(self._actions)
        agent_rewards = agent_rewards.astype(np.float32)
        team = self._scalar(agent_rewards)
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
        timeouts = dones & ~terminated
        # One dict per world is SB3's protocol; build them from rows and lists made in a few numpy calls. The list
        # holds the arrays too, for the replay buffer (BatchedInfos).
        info_dicts: list[dict[str, Any]] = [
            {
                "agent_rewards": rewards,
                "agent_terminations": terms,
                "agent_truncations": truncs,
                "metrics": world_metrics,
                "TimeLimit.truncated": timeout,
            }
            for rewards, terms, truncs, world_metrics, timeout in zip(
                agent_rewards,
                terminations,
                truncations,
                self._metric_dicts(metrics),
                timeouts.tolist(),
                strict=True,
            )
        ]
        infos = BatchedInfos(info_dicts, agent_rewards, terminations, timeouts, self._state, next_state)
        if next_state is not None:
            for i, info in enumerate(infos):
                info["state"], info["next_state"] = self._state[i], next_state[i]
        ended = np.flatnonzero(dones)
        if len(ended):
            self._end_episodes(ended, observations, infos)
            # The batch returns new observation arrays every step: the ended rows can be overwritten.
            observations[dones] = self.batch.reset(worlds=dones)[dones]
            self._returns[dones] = 0.0
            self._lengths[dones] = 0
            if next_state is not None:
                next_state = self.batch.state()  # the new episodes' first states
        self._state = next_state
        if len(ended):
            self._store_reset_infos(ended)
        return observations, team, dones, infos

    def _scalar(self, agent_values: np.ndarray) -> np.ndarray:
        """``(worlds,)``: the mean (or sum) of ``(worlds, N)`` over every agent, or over ``reward_team``'s."""
        scored = agent_values if self._scalar_agents is None else agent_values[:, self._scalar_agents]
        return scored.sum(axis=1) if self.team_reward == "sum" else scored.mean(axis=1)

    def _end_episodes(self, ended: np.ndarray, observations: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """Monitor's work for the worlds whose episode ended: the records, and the CSV rows."""
        elapsed = round(time.time() - self._t_start, 6)
        returns = self._returns[ended].astype(np.float32)
        team_returns = self._scalar(returns)
        for row, i in enumerate(ended.tolist()):
            info = infos[i]
            if self.success_metric is not None:
                info["is_success"] = success_of(info["metrics"], self.success_metric)
            episode = {"r": round(float(team_returns[row]), 6), "l": int(self._lengths[i]), "t": elapsed}
            for key in self.info_keywords:
                episode[key] = info[key]
            info["agent_episode_returns"] = returns[row]
            info.update(team_return_infos(returns[row], self._team_indices, self.team_reward))
            info["episode"] = episode
            info["terminal_observation"] = observations[i].copy()
            if self._results_writer is not None:
                self._results_writer.write_row(episode)

    def close(self) -> None:
        if self._results_writer is not None:
            self._results_writer.close()
        self.batch.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [self.batch.render(i) for i in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return self.batch.render(0)


def batched_env_factory(env_id: Any, env_kwargs: dict[str, Any] | None = None) -> Callable[..., Any] | None:
    """The batched-env factory of a registered id (its ``BATCHED_ENV_TABLE`` entry), or ``None``.

    ``None`` as well when a keyword asks for something the batched form does not implement
    (its ``check_options`` raises), so the caller falls back to single envs.
    """
    if not isinstance(env_id, str) or not env_id.startswith(f"{NAMESPACE}/"):
        return None
    entry = BATCHED_ENV_TABLE.get(env_id.removeprefix(f"{NAMESPACE}/"))
    if entry is None or "teams" in (env_kwargs or {}):
        return None
    factory_path, defaults = entry
    factory = load_entry_point(factory_path)
    check = getattr(factory, "check_options", None)
    if check is not None:
        # reward_team is the VecEnv's, not the batch's (BatchedVecEnv scores the team's agents).
        options = {key: value for key, value in (env_kwargs or {}).items() if key != "reward_team"}
        try:
            check({**defaults, **options})
        except ValueError:
            return None
    return functools.partial(factory, **defaults)


def _batched_vec_env(
    batch: Any,
    team_reward: str,
    seed: int | None,
    start_index: int,
    monitor_dir: str | None,
    monitor_kwargs: dict[str, Any] | None,
    made_with: dict[str, Any],
) -> BatchedVecEnv:
    """The batched form of :func:`make_vec_env`: one Monitor file, world ``i`` seeded ``seed + start_index + i``."""
    monitor_file = None if monitor_dir is None else os.path.join(monitor_dir, str(start_index))
    info_keywords = tuple((monitor_kwargs or {}).get("info_keywords", ()))
    # reward_team is the VecEnv's (which agents the scalar reward follows), as JointEnv's for single envs.
    reward_team = made_with["env_kwargs"].get("reward_team")
    vec_env = BatchedVecEnv(batch, team_reward, monitor_file, info_keywords, made_with, reward_team)
    if seed is not None:
        vec_env.seed(seed + start_index)
    return vec_env


def make_vec_env(
    env_id: str | Callable[..., gym.Env],
    n_envs: int = 1,
    seed: int | None = None,
    start_index: int = 0,
    monitor_dir: str | None = None,
    wrapper_class: Callable[[gym.Env], gym.Env] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    vec_env_cls: type[VecEnv] | None = None,
    vec_env_kwargs: dict[str, Any] | None = None,
    monitor_kwargs: dict[str, Any] | None = None,
    wrapper_kwargs: dict[str, Any] | None = None,
    team_reward: str | None = None,
) -> VecEnv:
    """``n_envs`` copies of a registered env: its batched form where it has one, else SB3's ``make_vec_env``.

    The arguments are SB3's, plus ``team_reward``. An id of ``BATCHED_ENV_TABLE`` gets the batched
    form (a :class:`BatchedVecEnv`) unless a ``wrapper_class``, a ``vec_env_cls`` other than
    ``DummyVecEnv`` or a keyword the batch lacks is given; then SB3 builds ``vec_env_cls`` of single
    envs behind ``Monitor``, as it would.

    :param env_id: a registered id, such as ``"sb3_maddpg/SimpleSpread-v0"`` (or a callable: SB3's path)
    :param n_envs: number of worlds
    :param seed: world ``i`` is seeded with ``seed + start_index + i`` (as in SB3's ``make_vec_env``)
    :param start_index: index of the first world (its Monitor file's name and seed offset)
    :param monitor_dir: where the Monitor CSV goes (one file ``<start_index>.monitor.csv`` for a batch)
    :param wrapper_class: a gymnasium wrapper of each single env (rules out the batched form)
    :param env_kwargs: keywords of the env
    :param vec_env_cls: the ``VecEnv`` class for single envs
    :param vec_env_kwargs: keywords of ``vec_env_cls``
    :param monitor_kwargs: keywords of ``Monitor`` (the batch honours ``info_keywords``)
    :param wrapper_kwargs: keywords of ``wrapper_class``
    :param team_reward: ``"mean"`` (default) or ``"sum"`` of the agents' rewards
    :return: a ``VecEnv`` whose worlds are the env of ``gymnasium.make(env_id, **env_kwargs)``
    """
    env_kwargs = dict(env_kwargs or {})
    team_reward_kwarg = env_kwargs.pop("team_reward", "mean")
    team_reward = team_reward_kwarg if team_reward is None else team_reward
    batchable = wrapper_class is None and vec_env_cls in (None, DummyVecEnv)
    factory = batched_env_factory(env_id, env_kwargs) if batchable else None
    if factory is not None:
        made_with = {"env_id": env_id, "env_kwargs": dict(env_kwargs)}
        batch = factory(n_envs=n_envs, **{key: value for key, value in env_kwargs.items() if key != "reward_team"})
        return _batched_vec_env(batch, team_reward, seed, start_index, monitor_dir, monitor_kwargs, made_with)
    if isinstance(env_id, str):
        env_kwargs["team_reward"] = team_reward
    return sb3_make_vec_env(
        env_id,
        n_envs=n_envs,
        seed=seed,
        start_index=start_index,
        monitor_dir=monitor_dir,
        wrapper_class=wrapper_class,
        env_kwargs=env_kwargs,
        vec_env_cls=vec_env_cls,
        vec_env_kwargs=vec_env_kwargs,
        monitor_kwargs=monitor_kwargs,
        wrapper_kwargs=wrapper_kwargs,
    )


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
    if batchable and batched_env_factory(env_id, kwargs.get("env_kwargs")) is not None:
        return make_vec_env(env_id, **kwargs)
    return sb3_make(env_fn, **kwargs)


def use_batched_envs_in_rl_zoo3() -> None:
    """Make rl-zoo3's ``ExperimentManager.create_envs`` build batched envs for the ids that have them. Idempotent.

    rl-zoo3 calls SB3's ``make_vec_env`` with a closure over the env's spec; during
    ``create_envs`` that call goes to :func:`make_vec_env` with the experiment's env id and the
    same arguments (``n_envs`` from the YAML, ``seed``, ``env_kwargs``, ``monitor_dir``,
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
