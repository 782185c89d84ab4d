"""The joint-env adapter: one Gymnasium env over a PettingZoo ``ParallelEnv``.

SB3 steps one env with one observation array, one action array and a scalar reward. The
adapter stacks the agents along a leading axis (zero-padding the smaller ones), returns a
scalar team reward, and keeps everything per-agent in ``info``:

- ``info["agent_rewards"]``: ``float32 (n_agents,)``, the agents' own rewards;
- ``info["agent_terminations"]`` / ``info["agent_truncations"]``: ``bool (n_agents,)``, how each agent
  ended (it keeps its flag after it finished);
- ``info["agent_alive"]``: ``bool (n_agents,)``, from the first step an agent finishes in: the agents that
  took part in the step (an agent that terminates in a step is alive in it, and not from the next step on;
  see :mod:`~sb3_maddpg.envs.joint_agents`);
- ``info["metrics"]``: the env's task metrics (from its agents' infos), when it has any;
- ``info["agent_episode_returns"]``: on the last step of an episode, each agent's return;
- ``info["team_episode_returns"]``: on the last step, in an env of several teams, ``{team: return}``
  (the mean or sum over the team's agents, as ``team_reward``), also one scalar per team,
  ``info["team_return/<team>"]``, for ``Monitor``'s ``info_keywords``;
- ``info["is_success"]``: on the last step of an episode, where the env names its success metric
  (``success_metric``, a key of its metrics): whether that metric is non-zero (SB3's
  ``EvalCallback`` reports its mean as ``eval/success_rate``, rl-zoo3's ``plot_train -y success``
  reads it from the monitor files);
- ``info["state"]`` / ``info["next_state"]``: the global state before and after the step,
  when the env offers one (``state_space`` and ``state()``) and ``use_state`` is not ``False``.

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
from sb3_maddpg.envs.joint_agents import (
    AgentProgress,
    check_agent_count,
    check_parallel_env,
    env_name,
    load_entry_point,
    scalar_agents,
    success_of,
    team_indices,
    team_return_infos,
    warn_mixed_teams,
    warn_without_flags,
)
from sb3_maddpg.envs.joint_spaces import agent_dims, default_team, joint_spaces, make_joint_env

TEAM_REWARDS = ("mean", "sum")
__all__ = ["TEAM_REWARDS", "AgentSpec", "JointEnv", "load_entry_point", "make_joint_env", "success_of"]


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
    :param alive_flags: the centralised critics also see each agent's alive flag (for envs whose
        agents finish early: ``JointEnv(..., alive_flags=True)``)
    """

    names: tuple[str, ...]
    obs_dims: tuple[int, ...]
    act_dims: tuple[int, ...]
    discrete: bool
    teams: tuple[str, ...]
    state_dim: int | None = None
    alive_flags: bool = False

    def __post_init__(self) -> None:
        check_agent_count(self.names)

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


class JointEnv(gym.Env):
    """Turn a PettingZoo ``ParallelEnv`` into one Gymnasium env with stacked agent arrays.

    The episode lasts as long as the parallel env's: it ends when every agent has terminated or
    been truncated, or when the env's agent list is empty. An agent that finishes earlier leaves
    the step's dicts as PettingZoo removes it; from then on its observation row is zeros (where the
    env returns none), its reward 0 and its action is not passed to the env, and
    ``info["agent_alive"]`` marks it finished. The algorithms leave its later transitions out of its
    losses (see :class:`~sb3_maddpg.MultiAgentReplayBuffer`).

    :param env: the parallel env (an AEC env is refused: convert it with
        ``pettingzoo.utils.conversions.aec_to_parallel``)
    :param team_reward: ``"mean"`` (default) or ``"sum"`` of the agents' rewards, returned as the
        scalar reward that SB3's ``Monitor`` and ``evaluate_policy`` see
    :param teams: the team of each agent, as a mapping or a function of the agent's name;
        by default the name without its ``_<index>`` suffix (``adversary_0`` -> ``adversary``)
    :param check_finite: raise a clear error when an observation or reward is NaN or inf
    :param reward_team: the one team whose agents' rewards (their mean or sum, as ``team_reward``)
        make the scalar reward, for envs whose teams compete (``"agent"`` in mpe2's
        ``simple_tag``); ``None``: every agent's. An env with several teams and ``None`` warns once
    :param use_state: pass the env's global state (``state()``) in ``info`` and in the agents' spec for
        critics that read it: ``None`` (default) when the env has a Box ``state_space``; ``False``
        never calls ``state()`` (for envs whose ``state()`` fails, such as multiwalker's after a fall)
    :param alive_flags: the centralised critics also see each agent's alive flag besides the zeros of
        a finished agent (as SuperSuit's ``black_death`` gives, plus the flag); for envs whose agents
        finish early. ``False``: zeros alone, and the first early finish warns once
    """

    def __init__(
        self,
        env: ParallelEnv,
        team_reward: str = "mean",
        teams: Mapping[str, str] | Callable[[str], str] | None = None,
        check_finite: bool = True,
        reward_team: str | None = None,
        use_state: bool | None = None,
        alive_flags: bool = False,
    ) -> None:
        if team_reward not in TEAM_REWARDS:
            raise ValueError(f"team_reward must be one of {TEAM_REWARDS}, got {team_reward!r}.")
        check_parallel_env(env)
        self.par_env = env
        self.team_reward = team_reward
        self.check_finite = check_finite
        self.use_state, self.alive_flags = use_state, bool(alive_flags)
        self.agents: tuple[str, ...] = tuple(env.possible_agents)
        self._agent_set = frozenset(self.agents)
        check_agent_count(self.agents, env)
        self.agent_spec = self._build_spec(teams)
        self.reward_team = reward_team
        self._scalar_agents = scalar_agents(self.agent_spec.teams, reward_team)
        self._team_indices = team_indices(self.agent_spec.teams)
        if reward_team is None and not type(env).__module__.startswith("sb3_maddpg.envs"):
            # The package's envs say on their pages (and their YAMLs) what their scalar follows.
            warn_mixed_teams(env_name(env), self.agent_spec.teams)
        self._progress = AgentProgress(self.agents)
        self._warned_no_flags = False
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
        obs_dims, act_dims, discrete = agent_dims(self.par_env, self.agents)
        if callable(teams):
            team_of = teams
        elif teams is not None:
            team_of = teams.__getitem__
        else:
            team_of = default_team
        state_dim = None
        state_space = getattr(self.par_env, "state_space", None)
        if self.use_state and not isinstance(state_space, spaces.Box):
            raise ValueError(
                f"use_state=True, but {env_name(self.par_env)} has no Box state_space ({state_space}): "
                "pass use_state=None or False."
            )
        if self.use_state is not False and isinstance(state_space, spaces.Box):
            state_dim = int(np.prod(state_space.shape))
        return AgentSpec(
            names=self.agents,
            obs_dims=tuple(obs_dims),
            act_dims=tuple(act_dims),
            discrete=discrete,
            teams=tuple(team_of(a) for a in self.agents),
            state_dim=state_dim,
            alive_flags=self.alive_flags,
        )

    def _joint_spaces(self) -> tuple[spaces.Box, spaces.Space]:
        return joint_spaces(self.par_env, self.agents, self.agent_spec)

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
        complete = obs.keys() == self._agent_set
        if not complete and not obs.keys() <= self._agent_set:
            extra = sorted(obs.keys() - self._agent_set)
            raise RuntimeError(
                f"The env's observations name agents {extra}, which are not in its possible_agents "
                f"{list(self.agents)}: JointEnv cannot add agents mid-episode. List every agent in possible_agents."
            )
        if self._uniform_obs and complete:
            joint = np.array([obs[agent] for agent in self.agents], dtype=np.float32)
        else:  # an agent the env no longer returns (it finished) has a row of zeros
            joint = np.zeros(self.observation_space.shape, dtype=np.float32)
            for i, agent in enumerate(self.agents):
                if agent in obs:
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

    def _global_state(self) -> np.ndarray | None:
        if self.agent_spec.state_dim is None or self.use_state is False:
            return None
        try:
            state = self.par_env.state()
        except Exception as error:
            raise RuntimeError(
                f"{env_name(self.par_env)}.state() failed ({type(error).__name__}: {error}). JointEnv asks "
                "for the global state because the env has a state_space; pass JointEnv(env, use_state=False) "
                "to leave it out (the centralised critics then read the agents' observations)."
            ) from error
        return np.asarray(state, dtype=np.float32).reshape(-1)

    def set_use_state(self, use_state: bool) -> None:
        """Stop (``False``) asking the env for its global state: the algorithms call this when no critic
        reads it. The agents' spec keeps the state's size, so a model saved with it still fits."""
        self.use_state = use_state
        if use_state is False:
            self._state = None

    def _team_metrics(self, infos: Mapping[str, Any]) -> dict[str, float] | None:
        """The task metrics: the same in every agent's info, so the first agent's."""
        metrics = infos.get(self.agents[0], {}).get("metrics")
        return None if metrics is None else dict(metrics)

    # -- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        reset = self.par_env.reset(seed=seed, options=options)
        if not (isinstance(reset, tuple) and len(reset) == 2):
            raise TypeError(
                f"{env_name(self.par_env)}.reset returned {type(reset).__name__}, not (observations, infos): "
                "JointEnv needs a PettingZoo ParallelEnv (an AEC env's reset returns None; convert it with "
                "pettingzoo.utils.conversions.aec_to_parallel)."
            )
        obs, infos = reset
        self._returns[:] = 0.0
        self._progress.start(obs.keys() if obs.keys() != self._agent_set else self.agents)
        self._state = self._global_state()
        info: dict[str, Any] = {}
        metrics = self._team_metrics(infos)
        if metrics is not None:
            info["metrics"] = metrics
        if self._state is not None:
            info["state"] = self._state.copy()
        return self._stack_obs(obs), info

    def step(self, action: np.ndarray):
        progress = self._progress
        everyone_alive = progress.all_alive
        actions = self._split_actions(action)
        if not everyone_alive:
            actions = progress.live_actions(actions, getattr(self.par_env, "agents", None))
        obs, rewards, terminations, truncations, infos = self.par_env.step(actions)
        agents = self.agents
        if everyone_alive and rewards.keys() == self._agent_set:
            # Per-step conversions of a few values each: Python builtins beat numpy reductions here.
            reward_list = [float(rewards[a]) for a in agents]
            term_list = [bool(terminations[a]) for a in agents]
            trunc_list = [bool(truncations[a]) for a in agents]
        else:
            reward_list, term_list, trunc_list = progress.step_values(rewards, terminations, truncations)
        if self.check_finite and not math.isfinite(sum(reward_list)):
            bad = next(a for a, r in zip(agents, reward_list, strict=True) if not math.isfinite(r))
            raise ValueError(f"The env returned a NaN or inf reward for agent {bad!r}: fix the env's reward function.")
        alive = None if everyone_alive else progress.alive.copy()  # who took part in this step
        if (any(term_list) or any(trunc_list)) and not (everyone_alive and (all(term_list) or all(trunc_list))):
            progress.finish(term_list, trunc_list)
            done = not progress.alive.any() or not getattr(self.par_env, "agents", True)
            terminated = done and not (progress.truncated.any() or progress.alive.any())
            if not (done or self.alive_flags or self._warned_no_flags):
                self._warned_no_flags = True
                warn_without_flags(env_name(self.par_env), agents, progress.alive)
        else:  # nobody ended, or everyone at once (every env of this package)
            terminated = all(term_list)
            done = terminated or any(trunc_list)
        agent_rewards = np.array(reward_list, dtype=np.float32)
        self._returns += agent_rewards
        info: dict[str, Any] = {
            "agent_rewards": agent_rewards,
            "agent_terminations": np.array(term_list),
            "agent_truncations": np.array(trunc_list),
        }
        if alive is not None or not progress.all_alive:  # absent while every agent plays, as in batched envs
            info["agent_alive"] = np.ones(len(agents), dtype=bool) if alive is None else alive
        metrics = self._team_metrics(infos)
        if metrics is not None:
            info["metrics"] = metrics
        if self._state is not None:
            info["state"] = self._state
            self._state = self._global_state()
            info["next_state"] = self._state.copy()
        if done:
            self._end_episode(info, metrics)
        return self._stack_obs(obs), self._scalar(reward_list), terminated, done and not terminated, info

    def _scalar(self, reward_list: list[float]) -> float:
        """The scalar reward: the mean (or sum) over every agent, or over ``reward_team``'s agents."""
        chosen = self._scalar_agents
        team = sum(reward_list) if chosen is None else sum(reward_list[i] for i in chosen)
        if self.team_reward == "mean":
            team /= len(self.agents) if chosen is None else len(chosen)
        return team

    def _end_episode(self, info: dict[str, Any], metrics: Mapping[str, float] | None) -> None:
        info["agent_episode_returns"] = self._returns.astype(np.float32)
        info.update(team_return_infos(self._returns, self._team_indices, self.team_reward))
        if self.success_metric is not None:
            info["is_success"] = success_of(metrics, self.success_metric)

    def render(self):
        return self.par_env.render()

    def close(self) -> None:
        self.par_env.close()
