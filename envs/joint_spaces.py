"""The joint spaces of :class:`~sb3_maddpg.envs.JointEnv`, and the factory Gymnasium's registry calls.

The adapter imports neither torch nor SB3.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from sb3_maddpg.envs.joint_agents import load_entry_point

#: make_joint_env's keywords that are JointEnv's (the rest go to the parallel env).
JOINT_ENV_KEYWORDS = ("check_finite", "reward_team", "use_state", "alive_flags")


def default_team(agent: str) -> str:
    """``adversary_0`` -> ``adversary``: mpe2 and PettingZoo name agents ``<role>_<index>``."""
    head, _, tail = agent.rpartition("_")
    return head if head and tail.isdigit() else agent


def agent_dims(par_env: Any, agents: Sequence[str]) -> tuple[list[int], list[int], bool]:
    """Each agent's observation and action sizes, and whether the actions are discrete.

    :raises ValueError: for spaces other than Box observations and all-Box or all-Discrete actions
    """
    obs_dims, act_dims, kinds = [], [], set()
    for agent in agents:
        obs_space, act_space = par_env.observation_space(agent), par_env.action_space(agent)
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
    return obs_dims, act_dims, "discrete" in kinds


def joint_spaces(par_env: Any, agents: Sequence[str], spec: Any) -> tuple[spaces.Box, spaces.Space]:
    """The joint observation and action spaces: every agent's stacked along a leading axis, padded."""
    spec = spec
    n, obs_dim = spec.n_agents, spec.max_obs_dim
    obs_low = np.full((n, obs_dim), -np.inf, dtype=np.float32)
    obs_high = np.full((n, obs_dim), np.inf, dtype=np.float32)
    for i, agent in enumerate(agents):
        space = par_env.observation_space(agent)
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
    for i, agent in enumerate(agents):
        space = par_env.action_space(agent)
        act_low[i, : spec.act_dims[i]] = np.asarray(space.low, dtype=np.float32).reshape(-1)
        act_high[i, : spec.act_dims[i]] = np.asarray(space.high, dtype=np.float32).reshape(-1)
    return observation_space, spaces.Box(act_low, act_high, dtype=np.float32)


def make_joint_env(
    parallel_env_fn: Callable[..., ParallelEnv] | str,
    team_reward: str = "mean",
    teams: Mapping[str, str] | Callable[[str], str] | None = None,
    **env_kwargs: Any,
) -> Any:
    """Build a :class:`~sb3_maddpg.envs.JointEnv` from a parallel-env factory (a callable or ``"module:attr"``).

    Gymnasium's ``make`` passes every keyword here: the adapter's own (``team_reward``, ``teams``,
    ``reward_team``, ``use_state``, ``alive_flags``, ``check_finite``) are taken out, the rest
    (``render_mode``, ``continuous_actions``, ...) go to the env.
    """
    from sb3_maddpg.envs.joint_env import JointEnv  # here: joint_env imports this module

    if isinstance(parallel_env_fn, str):
        parallel_env_fn = load_entry_point(parallel_env_fn)
    joint_kwargs = {key: env_kwargs.pop(key) for key in JOINT_ENV_KEYWORDS if key in env_kwargs}
    return JointEnv(parallel_env_fn(**env_kwargs), team_reward=team_reward, teams=teams, **joint_kwargs)
