"""What :class:`~sb3_maddpg.envs.JointEnv` keeps of agents that finish early and of competing teams.

A PettingZoo episode goes on while any agent is in it: an agent that terminates (or is truncated)
leaves the env's ``agents`` list after that step, and the others keep playing. The joint env does
the same, stacked: its episode ends when every agent has finished (or the env's agent list is
empty). A finished agent's row of the joint observation is zeros once the env stops returning it
(as SuperSuit's ``black_death`` gives), its reward is 0, its action is not passed to the env, and
``info["agent_alive"]`` says which agents took part in each step. :class:`AgentProgress` holds that
bookkeeping; the env's own stepping stays a few list operations while every agent is alive.

The adapter imports neither torch nor SB3.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Collection, Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from pettingzoo.utils.env import AECEnv

#: The (env name, teams) pairs already warned about: the mixed-teams warning is given once per process.
_WARNED_MIXED_TEAMS: set[tuple[str, tuple[str, ...]]] = set()


class AgentProgress:
    """Which agents are still in the episode, and how each one that left it ended.

    :param names: every agent, in the joint arrays' order
    """

    def __init__(self, names: Sequence[str]) -> None:
        self.names = tuple(names)
        self.index = {name: i for i, name in enumerate(self.names)}
        n = len(self.names)
        #: Whether each agent is in the episode (has not terminated or been truncated).
        self.alive = np.ones(n, dtype=bool)
        self.terminated = np.zeros(n, dtype=bool)
        self.truncated = np.zeros(n, dtype=bool)
        #: ``alive.all()``, kept as a Python bool: the joint env reads it every step.
        self.all_alive = True

    def start(self, present: Collection[str]) -> None:
        """A new episode with the agents ``present`` at reset (an env may start with fewer than all)."""
        unknown = sorted(set(present) - set(self.names))
        if unknown:
            raise RuntimeError(
                f"The env's reset returned agents {unknown} that are not in its possible_agents "
                f"{list(self.names)}: list every agent the env can have in possible_agents."
            )
        self.alive[:] = [name in present for name in self.names]
        self.all_alive = bool(self.alive.all())
        self.terminated[:] = False
        self.truncated[:] = False

    def live_actions(self, actions: dict[str, Any], env_agents: Iterable[str] | None) -> dict[str, Any]:
        """The actions the env takes: those of the agents it still lists (as SuperSuit's ``black_death``)."""
        if env_agents is None:
            return {name: actions[name] for name in self.names if self.alive[self.index[name]]}
        return {name: actions[name] for name in env_agents if name in actions}

    def step_values(
        self, rewards: Mapping[str, Any], terminations: Mapping[str, Any], truncations: Mapping[str, Any]
    ) -> tuple[list[float], list[bool], list[bool]]:
        """Each agent's reward, termination and truncation of a step where some agent is (or goes) missing.

        An agent that had finished before the step gets reward 0 and keeps its final flags. An agent
        in the episode must be in the step's dicts; one that had finished must not come back to life.
        """
        for name in rewards:
            if name not in self.index:
                raise RuntimeError(
                    f"The env's rewards name agent {name!r}, which is not in its possible_agents "
                    f"{list(self.names)}: JointEnv cannot add agents mid-episode. List every agent in possible_agents."
                )
        missing = [name for name, alive in zip(self.names, self.alive, strict=True) if alive and name not in rewards]
        if missing:
            raise RuntimeError(
                f"The env's rewards changed agents mid-episode (missing {missing}, unexpected []): these agents "
                "left the env without a termination or truncation. A PettingZoo env reports an agent's "
                "termination (or truncation) in the step it leaves, and removes it from its agents afterwards."
            )
        reward_list, term_list, trunc_list = [], [], []
        for i, name in enumerate(self.names):
            if self.alive[i]:
                reward_list.append(float(rewards[name]))
                term_list.append(bool(terminations[name]))
                trunc_list.append(bool(truncations[name]))
                continue
            if name in terminations and not (terminations[name] or truncations.get(name, False)):
                raise RuntimeError(
                    f"Agent {name!r} is back in the env after it finished (or was absent at reset): JointEnv "
                    "cannot add agents mid-episode. Keep every agent from reset on, and end an agent once."
                )
            reward_list.append(0.0)
            term_list.append(bool(self.terminated[i]))
            trunc_list.append(bool(self.truncated[i]))
        return reward_list, term_list, trunc_list

    def finish(self, term_list: list[bool], trunc_list: list[bool]) -> None:
        """Record the agents that ended in this step."""
        ended = self.alive & (np.array(term_list) | np.array(trunc_list))
        self.terminated |= ended & np.array(term_list)
        self.truncated |= ended & ~np.array(term_list)
        self.alive &= ~ended
        self.all_alive = bool(self.alive.all())


def env_name(env: Any) -> str:
    """What messages call the env: its ``metadata["name"]`` (a wrapper's is its env's), else its class name."""
    name = getattr(env, "metadata", {}).get("name")
    return str(name) if name else type(env).__name__


def team_indices(teams: Sequence[str]) -> dict[str, np.ndarray]:
    """Each team's agent indices, teams in the order of their first agent."""
    return {team: np.flatnonzero(np.array(teams) == team) for team in dict.fromkeys(teams)}


def team_return_infos(returns: np.ndarray, teams: Mapping[str, np.ndarray], team_reward: str) -> dict[str, Any]:
    """The episode-end infos of an env of several teams: ``team_episode_returns`` and ``team_return/<team>``
    (each team's mean or sum, as ``team_reward``, of its agents' returns); none for one team (the episode's return)."""
    if len(teams) < 2:
        return {}
    reduce = np.mean if team_reward == "mean" else np.sum
    team_returns = {team: float(reduce(returns[rows])) for team, rows in teams.items()}
    return {"team_episode_returns": team_returns, **{f"team_return/{team}": v for team, v in team_returns.items()}}


def scalar_agents(teams: Sequence[str], reward_team: str | None) -> list[int] | None:
    """The agents whose rewards make the scalar reward: those of ``reward_team`` (``None``: every agent).

    :raises ValueError: for a team no agent belongs to, naming the env's teams
    """
    if reward_team is None:
        return None
    if reward_team not in teams:
        raise ValueError(
            f"reward_team={reward_team!r} is not a team of this env; its teams are {list(dict.fromkeys(teams))}. "
            "Name one of them, or pass reward_team=None for the mean (or sum) over every agent."
        )
    return [i for i, team in enumerate(teams) if team == reward_team]


def warn_mixed_teams(env_name: str, teams: Sequence[str]) -> None:
    """Warn, once per env and teams, that the scalar reward mixes the rewards of several teams."""
    distinct = tuple(dict.fromkeys(teams))
    if len(distinct) < 2 or (env_name, distinct) in _WARNED_MIXED_TEAMS:
        return
    _WARNED_MIXED_TEAMS.add((env_name, distinct))
    warnings.warn(
        f"{env_name} has several teams {list(distinct)}, and JointEnv's scalar reward (what Monitor, "
        "evaluate_policy and EvalCallback's best model see) mixes their rewards. Where they compete, pass "
        f"JointEnv(env, reward_team={distinct[0]!r}) (or another team) so the scalar follows one team; where "
        "they share one reward, pass teams= to put every agent in one team. Each team's return is in "
        "info['team_episode_returns'] either way.",
        UserWarning,
        stacklevel=3,
    )


def warn_without_flags(env_name: str, names: Sequence[str], alive: np.ndarray) -> None:
    """Warn that agents finished early while the critics get no alive flags (``alive_flags=False``)."""
    finished = [name for name, is_alive in zip(names, alive, strict=True) if not is_alive]
    warnings.warn(
        f"In {env_name}, agents {finished} finished while others play on. The episode goes on, their later "
        "transitions are left out of their losses, and the centralised critics see them as zeros; pass "
        "JointEnv(env, alive_flags=True) to also give the critics each agent's alive flag.",
        UserWarning,
        stacklevel=3,
    )


def check_parallel_env(env: Any) -> None:
    """Refuse what is not a PettingZoo ``ParallelEnv`` with an error naming it and the fix."""
    if isinstance(env, AECEnv) or (hasattr(env, "agent_iter") and hasattr(env, "last")):
        raise TypeError(
            f"{type(env).__name__} is a PettingZoo AEC env (agents act in turn); JointEnv steps every agent at "
            "once. Convert it: JointEnv(pettingzoo.utils.conversions.aec_to_parallel(env)), or use the "
            "module's parallel_env()."
        )
    if not (hasattr(env, "possible_agents") and hasattr(env, "observation_space") and hasattr(env, "step")):
        raise TypeError(
            f"JointEnv wraps a PettingZoo ParallelEnv (possible_agents, observation_space(agent), "
            f"action_space(agent), reset, step), got {type(env).__name__}."
        )


def check_agent_count(agents: Sequence[str], env: Any = None) -> None:
    """Refuse no agents (an agent spec's; ``max_obs_dim`` would fail with "max() arg is an empty sequence"), and
    a ``ParallelEnv`` ``env`` of fewer than two, with errors naming the fix."""
    if env is None and not agents:
        raise ValueError(
            "The env has 0 agents: the joint spaces' first axis (Box(n_agents, obs_dim), one action per agent) is "
            "empty, or the ParallelEnv's possible_agents is. Give the env its agents: MADDPG, IDDPG and MATD3 need "
            "at least two."
        )
    if env is not None and not agents:
        raise ValueError(
            f"{type(env).__name__} has no agents: its possible_agents is empty. Set possible_agents to the agents' "
            "names in the env's __init__ (PettingZoo's ParallelEnv API), before JointEnv reads it; MADDPG, IDDPG and "
            "MATD3 need at least two agents."
        )
    if env is not None and len(agents) < 2:
        raise ValueError(
            f"{type(env).__name__} has {len(agents)} agent(s): MADDPG and IDDPG need at least two. "
            "For a single-agent env use SB3's TD3 or DDPG directly."
        )


def success_of(metrics: Mapping[str, float] | None, success_metric: str) -> bool:
    """The episode's success: whether its metric ``success_metric`` is non-zero at the last step."""
    if metrics is None or success_metric not in metrics:
        raise KeyError(
            f"The env names success_metric={success_metric!r}, which is not among its metrics "
            f"{sorted(metrics or {})}: name one of them, or None."
        )
    return bool(metrics[success_metric])


def load_entry_point(entry_point: str) -> Callable[..., Any]:
    """The object an entry point ``"module.path:attr"`` names (as Gymnasium's registry spells them)."""
    module_name, _, attr = entry_point.partition(":")
    return getattr(importlib.import_module(module_name), attr)
