"""The joint-env adapter: one Gymnasium env over a PettingZoo ``ParallelEnv``.

SB3 steps one env with one observation array, one action array and a scalar reward. The
adapter stacks the agents along a leading axis (zero-padding the smaller ones), returns a
scalar team reward, and keeps everything per-agent in ``info``:

- ``info["agent_rewards"]``: ``float32 (n_agents,)``, the agents' own rewards;
- ``info["agent_terminations"]`` / ``info["agent_truncations"]``: ``bool (n_agents,)``;
- ``info["metrics"]``: the env's task metrics (from its agents' infos), when it has any;
- ``info["agent_episode_returns"]``: on the last step of an episode, each agent's return;
- ``info["is_success"]``: on the last step of an episode, where the env names its success metric
  (``success_metric``, a key of its metrics): whether that metric is non-zero (SB3's
  ``EvalCallback`` reports its mean as ``eval/success_rate``, rl-zoo3's ``plot_train -y success``
  reads it from the monitor files);
- ``info["state"]`` / ``info["next_state"]``: the global state before and after the step,
  when the env offers one (``state_space`` and ``state()``).

The adapter imports neither torch nor SB3.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from sb3_maddpg.envs.checks import check_finite_actions, check_integer_actions

TEAM_REWARDS = ("mean", "sum")


@dataclass(frozen=True)
class AgentSpec:
    """What the algorithms need to know about the agents behind a joint env.

    It is saved with a model, so a model loaded without an env still knows its agents.

    :param names: the agents' names, in the order of the joint arrays' leading axis
    :param obs_dims: each agent's true observation size (the joint array is padded to the max)
    :param act_dims: each agent's action size (Box) or number of actions (Discrete)
    :param discrete: whether the actions are ``Discrete`` (else ``Box``)
    :param teams: each agent's team name (agents of one team share a reward or an index)
    :param state_dim: the size of the env's global state, or ``None`` when it offers none
    """

    names: tuple[str, ...]
    obs_dims: tuple[int, ...]
    act_dims: tuple[int, ...]
    discrete: bool
    teams: tuple[str, ...]
    state_dim: int | None = None

    @property
    def n_agents(self) -> int:
        return len(self.names)

    @property
    def max_obs_dim(self) -> int:
        return max(self.obs_dims)

    @property
    def max_act_dim(self) -> int:
        return max(self.act_dims)

    def describe(self) -> str:
        kind = "discrete" if self.discrete else "continuous"
        dims = f"obs dims {list(self.obs_dims)}, action dims {list(self.act_dims)}"
        return f"{self.n_agents} agents {list(self.names)} ({kind} actions, {dims})"

    @classmethod
    def from_spaces(cls, observation_space: spaces.Space, action_space: spaces.Space) -> AgentSpec:
        """Infer a spec from joint spaces alone (every agent full-size, one team)."""
        if not isinstance(observation_space, spaces.Box) or len(observation_space.shape) != 2:
            raise ValueError(
                f"A multi-agent env needs a joint observation space Box(n_agents, obs_dim), got {observation_space}. "
                "Wrap a PettingZoo ParallelEnv with sb3_maddpg.envs.JointEnv."
            )
        n_agents, obs_dim = observation_space.shape
        if isinstance(action_space, spaces.MultiDiscrete):
            act_dims, discrete = tuple(int(n) for n in action_space.nvec.reshape(-1)), True
        elif isinstance(action_space, spaces.Box) and len(action_space.shape) == 2:
            act_dims, discrete = (int(action_space.shape[1]),) * action_space.shape[0], False
        else:
            raise ValueError(
                "A multi-agent env needs a joint action space Box(n_agents, act_dim) or MultiDiscrete, "
                f"got {action_space}."
            )
        if len(act_dims) != n_agents:
            raise ValueError(f"The observation space has {n_agents} agents but the action space has {len(act_dims)}.")
        names = tuple(f"agent_{i}" for i in range(n_agents))
        return cls(names, (int(obs_dim),) * n_agents, act_dims, discrete, ("team",) * n_agents)


def _default_team(agent: str) -> str:
    """``adversary_0`` -> ``adversary``: mpe2 and PettingZoo name agents ``<role>_<index>``."""
    head, _, tail = agent.rpartition("_")
    return head if head and tail.isdigit() else agent


class JointEnv(gym.Env):
    """Turn a PettingZoo ``ParallelEnv`` into one Gymnasium env with stacked agent arrays.

    :param env: the parallel env (all agents present from reset to the end of the episode)
    :param team_reward: ``"mean"`` (default) or ``"sum"`` of the agents' rewards, returned as the
        scalar reward that SB3's ``Monitor`` and ``evaluate_policy`` see
    :param teams: the team of each agent, as a mapping or a function of the agent's name;
        by default the name without its ``_<index>`` suffix (``adversary_0`` -> ``adversary``)
    :param check_finite: raise a clear error when an observation or reward is NaN or inf
    """

    def __init__(
        self,
        env: ParallelEnv,
        team_reward: str = "mean",
        teams: Mapping[str, str] | Callable[[str], str] | None = None,
        check_finite: bool = True,
    ) -> None:
        if team_reward not in TEAM_REWARDS:
            raise ValueError(f"team_reward must be one of {TEAM_REWARDS}, got {team_reward!r}.")
        self.par_env = env
        self.team_reward = team_reward
        self.check_finite = check_finite
        self.agents: tuple[str, ...] = tuple(env.possible_agents)
        self._agent_set = frozenset(self.agents)
        if len(self.agents) < 2:
            raise ValueError(
                f"{type(env).__name__} has {len(self.agents)} agent(s): MADDPG and IDDPG need at least two. "
                "For a single-agent env use SB3's TD3 or DDPG directly."
            )
        self.agent_spec = self._build_spec(teams)
        self.observation_space, self.action_space = self._joint_spaces()
        self._cache_layouts()
        self.metadata = dict(getattr(env, "metadata", {}))
        self.render_mode = getattr(env, "render_mode", None)
        #: The metric whose final value is the episode's success (``info["is_success"]``), or ``None``.
        self.success_metric: str | None = getattr(env, "success_metric", None)
        self._returns = np.zeros(self.agent_spec.n_agents, dtype=np.float64)
        self._state: np.ndarray | None = None

    # -- spaces ---------------------------------------------------------------------------
    def _build_spec(self, teams: Mapping[str, str] | Callable[[str], str] | None) -> AgentSpec:
        obs_dims, act_dims, kinds = [], [], set()
        for agent in self.agents:
            obs_space, act_space = self.par_env.observation_space(agent), self.par_env.action_space(agent)
            if not isinstance(obs_space, spaces.Box):
                raise ValueError(
                    f"Agent {agent!r} has observation space {obs_space}: only Box observations are supported "
                    "(flatten others with gymnasium.spaces.flatten or supersuit's flatten wrappers)."
                )
            obs_dims.append(int(np.prod(obs_space.shape)))
            if isinstance(act_space, spaces.Discrete):
                act_dims.append(int(act_space.n))
                kinds.add("discrete")
            elif isinstance(act_space, spaces.Box):
                act_dims.append(int(np.prod(act_space.shape)))
                kinds.add("box")
            else:
                raise ValueError(
                    f"Agent {agent!r} has action space {act_space}: only Box and Discrete actions are supported."
                )
        if len(kinds) > 1:
            raise ValueError("All agents must have the same kind of action space (all Box or all Discrete).")
        if callable(teams):
            team_of = teams
        elif teams is not None:
            team_of = teams.__getitem__
        else:
            team_of = _default_team
        state_dim = None
        state_space = getattr(self.par_env, "state_space", None)
        if isinstance(state_space, spaces.Box):
            state_dim = int(np.prod(state_space.shape))
        return AgentSpec(
            names=self.agents,
            obs_dims=tuple(obs_dims),
            act_dims=tuple(act_dims),
            discrete="discrete" in kinds,
            teams=tuple(team_of(a) for a in self.agents),
            state_dim=state_dim,
        )

    def _joint_spaces(self) -> tuple[spaces.Box, spaces.Space]:
        spec = self.agent_spec
        n, obs_dim = spec.n_agents, spec.max_obs_dim
        obs_low = np.full((n, obs_dim), -np.inf, dtype=np.float32)
        obs_high = np.full((n, obs_dim), np.inf, dtype=np.float32)
        for i, agent in enumerate(self.agents):
            space = self.par_env.observation_space(agent)
            obs_low[i, : spec.obs_dims[i]] = np.asarray(space.low, dtype=np.float32).reshape(-1)
            obs_high[i, : spec.obs_dims[i]] = np.asarray(space.high, dtype=np.float32).reshape(-1)
        # Padded entries are always zero: bound them to [0, 0] so the space stays exact.
        for i in range(n):
            obs_low[i, spec.obs_dims[i] :] = 0.0
            obs_high[i, spec.obs_dims[i] :] = 0.0
        observation_space = spaces.Box(obs_low, obs_high, dtype=np.float32)
        if spec.discrete:
            return observation_space, spaces.MultiDiscrete(np.array(spec.act_dims, dtype=np.int64))
        act_dim = spec.max_act_dim
        # Padded action dims keep low < high, else SB3's action scaling divides by zero.
        act_low = np.full((n, act_dim), -1.0, dtype=np.float32)
        act_high = np.full((n, act_dim), 1.0, dtype=np.float32)
        for i, agent in enumerate(self.agents):
            space = self.par_env.action_space(agent)
            act_low[i, : spec.act_dims[i]] = np.asarray(space.low, dtype=np.float32).reshape(-1)
            act_high[i, : spec.act_dims[i]] = np.asarray(space.high, dtype=np.float32).reshape(-1)
        return observation_space, spaces.Box(act_low, act_high, dtype=np.float32)

    def _cache_layouts(self) -> None:
        """Precompute the per-agent shapes so stepping converts with one array operation."""
        spec = self.agent_spec
        self._uniform_obs = len(set(spec.obs_dims)) == 1 and all(
            len(self.par_env.observation_space(a).shape) == 1 for a in self.agents
        )
        if spec.discrete:
            return
        act_spaces = [self.par_env.action_space(a) for a in self.agents]
        self._action_layout = [
            (agent, dim, space.shape, space.dtype)
            for agent, dim, space in zip(self.agents, spec.act_dims, act_spaces, strict=True)
        ]
        self._action_dtype = act_spaces[0].dtype
        self._uniform_actions = len({(s.shape, s.dtype) for s in act_spaces}) == 1 and act_spaces[0].shape == (
            spec.max_act_dim,
        )

    # -- conversion -----------------------------------------------------------------------
    def _stack_obs(self, obs: Mapping[str, Any]) -> np.ndarray:
        if obs.keys() != self._agent_set:
            self._check_agents(obs.keys(), "observations")
        if self._uniform_obs:
            joint = np.array([obs[agent] for agent in self.agents], dtype=np.float32)
        else:
            joint = np.zeros(self.observation_space.shape, dtype=np.float32)
            for i, agent in enumerate(self.agents):
                joint[i, : self.agent_spec.obs_dims[i]] = np.asarray(obs[agent], dtype=np.float32).reshape(-1)
        # One reduction: a NaN or inf anywhere makes the sum non-finite (then find the agent).
        if self.check_finite and not math.isfinite(float(joint.sum())) and not np.isfinite(joint).all():
            bad = self.agents[int(np.nonzero(~np.isfinite(joint).all(axis=1))[0][0])]
            raise ValueError(
                f"The env returned a NaN or inf observation for agent {bad!r}: fix the env, "
                "or clip its observations before they reach the learner."
            )
        return joint

    def _split_actions(self, action: np.ndarray) -> dict[str, Any]:
        action = np.asarray(action)
        if action.shape != self.action_space.shape:
            raise ValueError(f"Expected a joint action of shape {self.action_space.shape}, got {action.shape}.")
        if self.agent_spec.discrete:
            # Integers in range, or an error naming the agent (int() would truncate 2.7 and fail on NaN).
            action = check_integer_actions(action, self.agents, self.action_space.nvec)
            return {agent: int(action[i]) for i, agent in enumerate(self.agents)}
        check_finite_actions(action, self.agents)  # np.clip keeps a NaN: refuse it before the env sees it
        # Clip here, once for all agents: mpe2 warns once per out-of-range action, which floods the logs.
        clipped = np.clip(action, self.action_space.low, self.action_space.high)
        if self._uniform_actions:
            return dict(zip(self.agents, clipped.astype(self._action_dtype), strict=True))
        return {
            agent: clipped[i, :dim].reshape(shape).astype(dtype)
            for i, (agent, dim, shape, dtype) in enumerate(self._action_layout)
        }

    def _check_agents(self, present: Any, what: str) -> None:
        if set(present) != set(self.agents):
            missing = sorted(set(self.agents) - set(present))
            extra = sorted(set(present) - set(self.agents))
            raise RuntimeError(
                f"The env's {what} changed agents mid-episode (missing {missing}, unexpected {extra}). "
                "JointEnv needs every agent from reset to the end of the episode; end the episode for all "
                "agents at once, or keep finished agents in with a no-op action."
            )

    def _global_state(self) -> np.ndarray | None:
        if self.agent_spec.state_dim is None:
            return None
        return np.asarray(self.par_env.state(), dtype=np.float32).reshape(-1)

    def _team_metrics(self, infos: Mapping[str, Any]) -> dict[str, float] | None:
        """The task metrics: the same in every agent's info, so the first agent's."""
        metrics = infos.get(self.agents[0], {}).get("metrics")
        return None if metrics is None else dict(metrics)

    # -- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs, infos = self.par_env.reset(seed=seed, options=options)
        self._returns[:] = 0.0
        self._state = self._global_state()
        info: dict[str, Any] = {}
        metrics = self._team_metrics(infos)
        if metrics is not None:
            info["metrics"] = metrics
        if self._state is not None:
            info["state"] = self._state.copy()
        return self._stack_obs(obs), info

    def step(self, action: np.ndarray):
        obs, rewards, terminations, truncations, infos = self.par_env.step(self._split_actions(action))
        if rewards.keys() != self._agent_set:
            self._check_agents(rewards.keys(), "rewards")
        agents = self.agents
        # Per-step conversions of a few values each: Python builtins beat numpy reductions here.
        reward_list = [float(rewards[a]) for a in agents]
        team = sum(reward_list)
        if self.check_finite and not math.isfinite(team):
            bad = next(a for a, r in zip(agents, reward_list, strict=True) if not math.isfinite(r))
            raise ValueError(f"The env returned a NaN or inf reward for agent {bad!r}: fix the env's reward function.")
        term_list = [bool(terminations[a]) for a in agents]
        trunc_list = [bool(truncations[a]) for a in agents]
        terminated = all(term_list)
        done = any(term_list) or any(trunc_list)
        agent_rewards = np.array(reward_list, dtype=np.float32)
        self._returns += agent_rewards
        info: dict[str, Any] = {
            "agent_rewards": agent_rewards,
            "agent_terminations": np.array(term_list),
            "agent_truncations": np.array(trunc_list),
        }
        metrics = self._team_metrics(infos)
        if metrics is not None:
            info["metrics"] = metrics
        if self._state is not None:
            info["state"] = self._state
            self._state = self._global_state()
            info["next_state"] = self._state.copy()
        if done:
            info["agent_episode_returns"] = self._returns.astype(np.float32)
            if self.success_metric is not None:
                info["is_success"] = success_of(metrics, self.success_metric)
        if self.team_reward == "mean":
            team /= len(agents)
        return self._stack_obs(obs), team, terminated, done and not terminated, info

    def render(self):
        return self.par_env.render()

    def close(self) -> None:
        self.par_env.close()


def success_of(metrics: Mapping[str, float] | None, success_metric: str) -> bool:
    """The episode's success: whether its metric ``success_metric`` is non-zero at the last step."""
    if metrics is None or success_metric not in metrics:
        raise KeyError(
            f"The env names success_metric={success_metric!r}, which is not among its metrics "
            f"{sorted(metrics or {})}: name one of them, or None."
        )
    return bool(metrics[success_metric])


def make_joint_env(
    parallel_env_fn: Callable[..., ParallelEnv] | str,
    team_reward: str = "mean",
    teams: Mapping[str, str] | Callable[[str], str] | None = None,
    **env_kwargs: Any,
) -> JointEnv:
    """Build a :class:`JointEnv` from a parallel-env factory (a callable or ``"module:attr"``).

    Gymnasium's ``make`` passes every keyword here: the adapter's own (``team_reward``,
    ``teams``) are taken out, the rest (``render_mode``, ``continuous_actions``, ...) go to
    the env.
    """
    if isinstance(parallel_env_fn, str):
        parallel_env_fn = load_entry_point(parallel_env_fn)
    return JointEnv(parallel_env_fn(**env_kwargs), team_reward=team_reward, teams=teams)


def load_entry_point(entry_point: str) -> Callable[..., Any]:
    """The object an entry point ``"module.path:attr"`` names (as Gymnasium's registry spells them)."""
    import importlib

    module_name, _, attr = entry_point.partition(":")
    return getattr(importlib.import_module(module_name), attr)
