"""A parameter-sharing PPO baseline through SuperSuit, the path PettingZoo's tutorials use.

:func:`make_supersuit_vec_env` turns a parallel env into an SB3 ``VecEnv`` in which every agent
of every env copy is one sub-env, so SB3's own PPO trains one policy shared by all agents (no
centralised critic)::

    import gymnasium
    from stable_baselines3 import PPO

    from sb3_maddpg.common.evaluation import evaluate_agents
    from sb3_maddpg.baselines import SharedPolicyAdapter, make_supersuit_vec_env

    venv = make_supersuit_vec_env("sb3_maddpg/SimpleSpread-v0", n_envs=8, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=128, batch_size=256, seed=0).learn(200_000)
    # Evaluate on the joint env, with the same metrics as MADDPG:
    result = evaluate_agents(SharedPolicyAdapter(model), gymnasium.make("sb3_maddpg/SimpleSpread-v0"))

What it takes care of:

- **identical spaces**: SuperSuit needs every agent to have the same spaces, so observations
  and actions are padded (``pad_observations_v0``, ``pad_action_space_v0``; a padded discrete
  action beyond an agent's own actions means action 0), and by default a one-hot agent id is
  appended to every observation (``agent_ids=True``), so one network can still act differently
  per agent, as the ``share_parameters`` option of MADDPG and IDDPG does;
- **seeding** (SB3 2.9 trap): SB3 calls ``env.seed(seed)``, which SuperSuit's ``ConcatVecEnv``
  does not have; here the seed is kept and given to the next ``reset`` (copy ``k`` of the env
  is reset with ``seed + k``, as SuperSuit does);
- **truncation** (SB3 2.9 trap): SuperSuit's SB3 wrapper merges truncations into terminations
  and drops the difference, so a time limit looks like a terminal state; here every done
  caused by a truncation alone carries ``info["TimeLimit.truncated"] = True`` (and SuperSuit's
  ``terminal_observation``), so PPO bootstraps through the time limit as it does on a
  ``TimeLimit``-wrapped gym env;
- **episode statistics**: a ``VecMonitor`` records each agent's episode return and length
  (``rollout/ep_rew_mean`` is the mean return per agent).

Off-policy learners (DQN, SAC) must not be used through SuperSuit's own SB3 wrapper for the
truncation reason above; this module's env gives them the right signal too.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pettingzoo
import supersuit as ss
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from supersuit.vector.sb3_vector_wrapper import SB3VecEnvWrapper

from sb3_maddpg.envs.registration import NAMESPACE


class SuperSuitVecEnv(SB3VecEnvWrapper):
    """SuperSuit's SB3 wrapper with SB3 2.9's seeding and truncation conventions.

    :param venv: the concatenated gymnasium vector env from ``concat_vec_envs_v1(...,
        base_class="gymnasium")``
    """

    def __init__(self, venv: Any) -> None:
        super().__init__(venv)
        self._seed: int | None = None

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        if attr_name == "render_mode":  # SuperSuit's answer is not one value per sub-env
            return [self.render_mode] * self.num_envs
        return super().get_attr(attr_name, indices)

    def seed(self, seed: int | None = None) -> list[int | None]:
        """Keep the seed for the next reset (SB3's ``VecEnv.seed`` convention)."""
        self._seed = seed
        return [None if seed is None else seed + i for i in range(self.num_envs)]

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None) -> np.ndarray:
        seed, self._seed = (self._seed if seed is None else seed), None
        observations, self.reset_infos = self.venv.reset(seed=seed, options=options)
        return observations

    def step_wait(self):
        observations, rewards, terminations, truncations, infos = self.venv.step_wait()
        terminations, truncations = np.asarray(terminations, dtype=bool), np.asarray(truncations, dtype=bool)
        dones = terminations | truncations
        for i in np.flatnonzero(dones):
            infos[i]["TimeLimit.truncated"] = bool(truncations[i] and not terminations[i])
        return observations, rewards, dones, infos


def _one_hot_ids(env: ParallelEnv) -> ParallelEnv:
    """Append a one-hot agent id (values 0 and 1, whatever the observation bounds) to every observation."""
    agents = list(env.possible_agents)
    n = len(agents)

    def observation(obs: np.ndarray, obs_space: spaces.Box, agent: str) -> np.ndarray:
        ids = np.zeros(n, dtype=obs_space.dtype)
        ids[agents.index(agent)] = 1.0
        return np.concatenate([np.asarray(obs, dtype=obs_space.dtype).reshape(-1), ids])

    def space(obs_space: spaces.Box) -> spaces.Box:
        low = np.concatenate([obs_space.low.reshape(-1), np.zeros(n, obs_space.dtype)])
        high = np.concatenate([obs_space.high.reshape(-1), np.ones(n, obs_space.dtype)])
        return spaces.Box(low, high, dtype=obs_space.dtype)

    return ss.observation_lambda_v0(env, observation, space)


def make_parallel_env(env_id_or_parallel_env: str | ParallelEnv, **env_kwargs: Any) -> ParallelEnv:
    """A PettingZoo parallel env from an id (``"sb3_maddpg/SimpleSpread-v0"`` or ``"SimpleSpread-v0"``) or as given."""
    if isinstance(env_id_or_parallel_env, ParallelEnv):
        if env_kwargs:
            raise ValueError("env_kwargs are for an env id; this env is already built.")
        return env_id_or_parallel_env
    if not isinstance(env_id_or_parallel_env, str):
        raise TypeError(
            f"Expected a PettingZoo ParallelEnv or an env id, got {type(env_id_or_parallel_env).__name__}: "
            "a joint (gymnasium) env cannot be split back into agents; pass its id or its parallel env."
        )
    env_id = env_id_or_parallel_env if "/" in env_id_or_parallel_env else f"{NAMESPACE}/{env_id_or_parallel_env}"
    return pettingzoo.make("parallel", env_id, **env_kwargs)


def make_supersuit_vec_env(
    env_id_or_parallel_env: str | ParallelEnv,
    n_envs: int = 1,
    seed: int | None = None,
    agent_ids: bool = True,
    num_cpus: int = 0,
    env_kwargs: dict[str, Any] | None = None,
) -> VecEnv:
    """An SB3 ``VecEnv`` with one sub-env per agent per env copy, for a parameter-sharing learner.

    :param env_id_or_parallel_env: a registered id or a PettingZoo ``ParallelEnv`` (every agent
        present for the whole episode, as all of this package's envs are)
    :param n_envs: env copies; the VecEnv has ``n_envs * n_agents`` sub-envs
    :param seed: the first reset's seed (copy ``k`` gets ``seed + k``); ``None`` leaves them unseeded
    :param agent_ids: append a one-hot agent id to each agent's observation
    :param num_cpus: worker processes for the copies (0: all in this process)
    :param env_kwargs: keyword arguments of the env (only with an id)
    :return: the VecEnv, wrapped in a ``VecMonitor``
    """
    env = make_parallel_env(env_id_or_parallel_env, **(env_kwargs or {}))
    kinds = {type(env.action_space(agent)) for agent in env.possible_agents}
    if not kinds <= {spaces.Box, spaces.Discrete} or len(kinds) != 1:
        raise ValueError(
            "SuperSuit pads Box or Discrete actions of one kind; this env's agents have "
            f"{sorted(kind.__name__ for kind in kinds)}."
        )
    env = ss.pad_action_space_v0(ss.pad_observations_v0(env))
    if agent_ids:
        env = _one_hot_ids(env)
    vec_env = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(env), n_envs, num_cpus=num_cpus)
    venv = SuperSuitVecEnv(vec_env)
    venv.seed(seed)
    return VecMonitor(venv)


class SharedPolicyAdapter:
    """Act on a joint env (:class:`~sb3_maddpg.envs.JointEnv`) with a policy trained through
    :func:`make_supersuit_vec_env`, so it is evaluated like MADDPG (same metrics, same episodes).

    The joint observation is already zero-padded the way SuperSuit pads; the adapter appends
    the agent ids, asks the shared policy for every agent's action at once, and maps a padded
    discrete action to action 0 (SuperSuit's rule).

    :param model: the trained SB3 model (anything with ``predict``)
    :param agent_ids: whether the model was trained with agent ids (:func:`make_supersuit_vec_env`'s)
    :param act_dims: discrete actions: each agent's number of actions, so a padded action is
        mapped to 0 (:meth:`for_env` reads them from the joint env)
    """

    def __init__(self, model: Any, agent_ids: bool = True, act_dims: tuple[int, ...] | None = None) -> None:
        self.model, self.agent_ids = model, agent_ids
        self.act_dims = None if act_dims is None else np.asarray(act_dims)

    @classmethod
    def for_env(cls, model: Any, env: gym.Env, agent_ids: bool = True) -> SharedPolicyAdapter:
        """An adapter for a joint env, knowing its agents' action counts."""
        spec = env.unwrapped.agent_spec
        return cls(model, agent_ids, spec.act_dims if spec.discrete else None)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        single = obs.ndim == 2
        joint = obs[None] if single else obs  # (rows, N, obs_dim)
        rows, n_agents = joint.shape[:2]
        if self.agent_ids:
            ids = np.broadcast_to(np.eye(n_agents, dtype=np.float32), (rows, n_agents, n_agents))
            joint = np.concatenate([joint, ids], axis=-1)
        actions, _ = self.model.predict(joint.reshape(rows * n_agents, -1), deterministic=deterministic)
        actions = actions.reshape(rows, n_agents, *actions.shape[1:])
        if self.act_dims is not None:
            actions = np.where(actions < self.act_dims, actions, 0)
        return (actions[0] if single else actions), state
