"""The replay buffer shared by MADDPG and IDDPG."""

from __future__ import annotations

from typing import Any, ClassVar, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.vec_env import VecNormalize


class MultiAgentReplayBufferSamples(NamedTuple):
    """A batch of joint transitions. ``B`` is the batch size, ``N`` the number of agents.

    ``dones`` and ``rewards`` are the team's (``(B, 1)``), as in SB3; ``agent_dones`` say
    whether each agent's value must not be bootstrapped (a termination, never a time limit).
    ``sample(..., team=False)`` leaves the team's two ``None``: MADDPG's update reads only the agents'.
    """

    observations: th.Tensor  # (B, N, obs_dim)
    actions: th.Tensor  # (B, N * act_dim) continuous, (B, N) discrete indices
    next_observations: th.Tensor  # (B, N, obs_dim)
    dones: th.Tensor | None  # (B, 1)
    rewards: th.Tensor | None  # (B, 1)
    agent_rewards: th.Tensor  # (B, N)
    agent_dones: th.Tensor  # (B, N)
    states: th.Tensor | None  # (B, state_dim), the env's global state, when stored
    next_states: th.Tensor | None
    sub_policies: th.Tensor | None = None  # (B, N) long: the sub-policy each agent acted with (ensembles)
    discounts: th.Tensor | None = None  # SB3's n-step field; always None here
    agent_alive: th.Tensor | None = None  # (B, N) float: 1 where the agent took part in the step; None: all did


class AgentStepArrays(NamedTuple):
    """One step of every env's per-agent values as ``(n_envs, ...)`` arrays: what
    :meth:`MultiAgentReplayBuffer.add` reads from the info dicts, given in a few arrays instead.

    :class:`~sb3_maddpg.common.vec_env.BatchedVecEnv` returns them with its infos
    (:class:`~sb3_maddpg.common.vec_env.BatchedInfos`), so that a step of every world is stored in a few
    array writes, not in a loop over the worlds.
    """

    agent_rewards: np.ndarray  # (n_envs, N) each agent's reward, info["agent_rewards"]
    agent_terminations: np.ndarray  # (n_envs, N) bool, info["agent_terminations"]
    truncated: np.ndarray  # (n_envs,) bool, info["TimeLimit.truncated"]
    states: np.ndarray | None = None  # (n_envs, state_dim) info["state"], when the env has a global state
    next_states: np.ndarray | None = None  # (n_envs, state_dim) info["next_state"]


class MultiAgentReplayBuffer(ReplayBuffer):
    """A :class:`~stable_baselines3.common.buffers.ReplayBuffer` that also keeps each agent's
    reward and termination (from the ``agent_rewards`` / ``agent_terminations`` infos of
    :class:`~sb3_maddpg.envs.JointEnv`) and, optionally, the env's global state.

    Every agent's transition sits at the same index, so one sample draws the same time steps
    for all agents (as in the paper's synchronised per-agent buffers).

    :param buffer_size: maximum number of transitions
    :param observation_space: the joint observation space ``Box(N, obs_dim)``
    :param action_space: the joint action space
    :param device: where sampled tensors go
    :param n_envs: number of parallel envs
    :param optimize_memory_usage: store each observation once (SB3's memory-efficient variant)
    :param handle_timeout_termination: treat time-limit truncations as non-terminal (bootstrap through
        them); ``False`` ends the value there as at a termination (needed with ``optimize_memory_usage``)
    :param n_agents: number of agents (defaults to the observation space's first axis)
    :param state_dim: size of the env's global state to store from ``info["state"]`` /
        ``info["next_state"]``; ``None`` stores none
    :param n_sub_policies: with policy ensembles (``> 1``), also store which sub-policy each
        agent acted with (``add``'s ``sub_policies``). Sampling stays uniform over the buffer, so the
        transitions of one sub-policy are a uniform sample of that sub-policy's own replay data.
    """

    #: Attributes that buffer files of earlier versions hold and this class no longer keeps: a file is read without
    #: them (``current_sub_policies``: the acting sub-policies are an argument of :meth:`add` now).
    retired_attributes: ClassVar[tuple[str, ...]] = ("current_sub_policies",)

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_agents: int | None = None,
        state_dim: int | None = None,
        n_sub_policies: int = 1,
    ) -> None:
        if optimize_memory_usage and handle_timeout_termination:
            # The next observation of a step is the next step's observation: at a time limit that is the
            # reset observation, so the value cannot be bootstrapped there (SB3's ReplayBuffer refuses it too).
            raise ValueError(
                "optimize_memory_usage=True keeps no final observation at a time limit, so it cannot bootstrap "
                "there: pass handle_timeout_termination=False (with MADDPG or IDDPG: "
                "replay_buffer_kwargs=dict(handle_timeout_termination=False)) to end the value at time limits as "
                "at terminations, as SB3 does, or use optimize_memory_usage=False."
            )
        super().__init__(
            buffer_size,
            observation_space,
            action_space,
            device=device,
            n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination,
        )
        self.n_agents = int(n_agents if n_agents is not None else observation_space.shape[0])
        self.state_dim = state_dim
        self.agent_rewards = np.zeros((self.buffer_size, self.n_envs, self.n_agents), dtype=np.float32)
        self.agent_dones = np.zeros((self.buffer_size, self.n_envs, self.n_agents), dtype=np.float32)
        if state_dim is not None:
            self.states = np.zeros((self.buffer_size, self.n_envs, state_dim), dtype=np.float32)
            self.next_states = np.zeros((self.buffer_size, self.n_envs, state_dim), dtype=np.float32)
        self.n_sub_policies = int(n_sub_policies)
        if self.n_sub_policies > 1:
            self.sub_policies = np.zeros((self.buffer_size, self.n_envs, self.n_agents), dtype=np.int16)
        #: ``(buffer_size, n_envs, N)`` bool, ``info["agent_alive"]``: whether each agent took part in the step
        #: (agents that finish early, :class:`~sb3_maddpg.envs.JointEnv`). Made at the first step where an agent
        #: is not alive; ``None`` until then, and for envs where every agent plays to the end.
        self.agent_alive: np.ndarray | None = None

    def add(
        self,
        obs: np.ndarray,
        next_obs: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
        sub_policies: np.ndarray | None = None,
        agent_arrays: AgentStepArrays | None = None,
    ) -> None:
        """SB3's ``add``, with each agent's reward and termination (and the global states).

        :param sub_policies: ``(n_envs, N)`` the sub-policy each agent acted with; required with
            ``n_sub_policies > 1``, refused without
        :param agent_arrays: the per-agent values of every env as arrays (a
            :class:`~sb3_maddpg.common.vec_env.BatchedInfos`' ``arrays``); ``None``: read from each of
            ``infos``, as any ``VecEnv`` of single envs gives them
        """
        if agent_arrays is None:
            self._add_agent_values_per_env(infos, reward, done)
        else:
            self._add_agent_values(agent_arrays, done)
        if (sub_policies is None) != (self.n_sub_policies == 1):
            raise ValueError(
                f"This buffer keeps {self.n_sub_policies} sub-policies per agent: add() takes sub_policies, the "
                "(n_envs, n_agents) indices that acted, exactly when n_sub_policies > 1 (MADDPG passes them)."
            )
        if sub_policies is not None:
            self.sub_policies[self.pos] = sub_policies
        super().add(obs, next_obs, action, reward, done, infos)

    def _add_agent_values(self, arrays: AgentStepArrays, done: np.ndarray) -> None:
        """Each agent's reward and termination (and the states) of every env, from the step's arrays."""
        expected = (self.n_envs, self.n_agents)
        if arrays.agent_rewards.shape != expected or arrays.agent_terminations.shape != expected:
            raise ValueError(
                f"agent_arrays hold rewards of shape {arrays.agent_rewards.shape} and terminations of shape "
                f"{arrays.agent_terminations.shape}; this buffer stores {expected} (n_envs, n_agents) per step."
            )
        # The episode ended without a time limit: a termination, whatever the per-agent flags say
        # (an outer wrapper may end it); a time limit ends nothing unless timeouts are not handled.
        ended = np.asarray(done, dtype=bool)
        team_terminated = ended & ~arrays.truncated if self.handle_timeout_termination else ended
        self.agent_rewards[self.pos] = arrays.agent_rewards
        self.agent_dones[self.pos] = arrays.agent_terminations | team_terminated[:, None]
        if self.state_dim is not None:
            self.states[self.pos] = arrays.states
            self.next_states[self.pos] = arrays.next_states
        if getattr(self, "agent_alive", None) is not None:  # the batched envs' agents all play to the end
            self.agent_alive[self.pos] = True

    def _add_agent_values_per_env(self, infos: list[dict[str, Any]], reward: np.ndarray, done: np.ndarray) -> None:
        """The same from the info dicts of any VecEnv, one env at a time."""
        if len(infos) != self.n_envs:
            raise ValueError(f"add() got {len(infos)} info dicts; this buffer stores {self.n_envs} envs per step.")
        pos = self.pos
        for env_idx, info in enumerate(infos):
            truncated = self.handle_timeout_termination and info.get("TimeLimit.truncated", False)
            team_terminated = float(done[env_idx]) * (1.0 - float(truncated))
            agent_rewards = info.get("agent_rewards")
            if agent_rewards is None:
                # Not a JointEnv: every agent gets the team reward and the team's termination.
                self.agent_rewards[pos, env_idx] = reward[env_idx]
                self.agent_dones[pos, env_idx] = team_terminated
            else:
                self.agent_rewards[pos, env_idx] = agent_rewards
                self.agent_dones[pos, env_idx] = np.maximum(info["agent_terminations"], team_terminated)
            if self.state_dim is not None:
                self.states[pos, env_idx] = info["state"]
                self.next_states[pos, env_idx] = info["next_state"]
            alive = info.get("agent_alive")
            if getattr(self, "agent_alive", None) is not None or (alive is not None and not alive.all()):
                self._alive_rows()[pos, env_idx] = True if alive is None else alive

    def _alive_rows(self) -> np.ndarray:
        """The alive mask, made (every earlier step: every agent alive) at the first step with a finished agent."""
        if getattr(self, "agent_alive", None) is None:  # a buffer saved before the mask existed has none
            self.agent_alive = np.ones((self.buffer_size, self.n_envs, self.n_agents), dtype=bool)
        return self.agent_alive

    def sample(
        self, batch_size: int, env: VecNormalize | None = None, team: bool = True
    ) -> MultiAgentReplayBufferSamples:
        """SB3's uniform sample.

        :param batch_size: transitions to draw
        :param env: the ``VecNormalize`` whose statistics normalise observations and rewards
        :param team: also the team's ``rewards`` and ``dones`` (``False``: ``None``, less work per update)
        """
        # SB3's draw (ReplayBuffer.sample), from the global generator that the algorithm's `seed` sets.
        if not self.optimize_memory_usage:
            batch_inds = np.random.randint(0, self.buffer_size if self.full else self.pos, size=batch_size)  # noqa: NPY002
        elif self.full:
            # One array holds obs and next_obs: index pos holds no valid transition.
            batch_inds = (np.random.randint(1, self.buffer_size, size=batch_size) + self.pos) % self.buffer_size  # noqa: NPY002
        else:
            batch_inds = np.random.randint(0, self.pos, size=batch_size)  # noqa: NPY002
        return self._get_samples(batch_inds, env, team)

    def _get_samples(
        self, batch_inds: np.ndarray, env: VecNormalize | None = None, team: bool = True
    ) -> MultiAgentReplayBufferSamples:
        # Re-implemented whole: SB3 draws the env indices inside, and every extra array needs the same ones.
        # The global generator, as in SB3: its seed is set by the algorithm's `seed`.
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # noqa: NPY002
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, env_indices]
        else:
            next_obs = self.next_observations[batch_inds, env_indices]
        # VecNormalize scales the team reward; the same scale serves each agent's reward.
        if env is not None and env.norm_reward:
            check_reward_scale(self.rewards[batch_inds, env_indices], self.agent_rewards[batch_inds, env_indices])
        observations = self._normalize_obs(self.observations[batch_inds, env_indices], env)
        dones = rewards = None
        if team:
            dones = (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(-1, 1)
            rewards = self._normalize_reward(self.rewards[batch_inds, env_indices].reshape(-1, 1), env)
        data = (
            observations,
            self.actions[batch_inds, env_indices],
            self._normalize_obs(next_obs, env),
            dones,
            rewards,
            self._normalize_reward(self.agent_rewards[batch_inds, env_indices], env),
            self.agent_dones[batch_inds, env_indices],
        )
        # Fancy indexing made every array afresh: the tensors can share their memory instead of copying it.
        tensors = tuple(None if array is None else self.to_torch(array, copy=False) for array in data)
        states = next_states = sub_policies = None
        if self.state_dim is not None:
            states = self.to_torch(self.states[batch_inds, env_indices], copy=False)
            next_states = self.to_torch(self.next_states[batch_inds, env_indices], copy=False)
        if self.n_sub_policies > 1:
            sub_policies = self.to_torch(self.sub_policies[batch_inds, env_indices], copy=False).long()
        alive = getattr(self, "agent_alive", None)
        if alive is not None:
            alive = self.to_torch(alive[batch_inds, env_indices].astype(np.float32), copy=False)
        return MultiAgentReplayBufferSamples(*tensors, states, next_states, sub_policies, agent_alive=alive)

    def check_fits(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        state_dim: int | None = None,
        n_sub_policies: int = 1,
        n_envs: int | None = None,
        source: str = "This replay buffer",
    ) -> None:
        """Raise a clear error when this buffer cannot serve a model with these spaces (a buffer loaded
        from a file into a model of other agents would fail inside ``learn``).

        :param observation_space: the model's joint observation space
        :param action_space: the model's joint action space
        :param state_dim: the global-state size the model's buffer stores (``None``: none)
        :param n_sub_policies: the model's sub-policies per agent (ensembles)
        :param n_envs: the number of envs the model steps (``None``: not checked, a model without an env)
        :param source: what the message calls the buffer (a file name, say)
        """
        problems = []
        n_agents = int(observation_space.shape[0])
        if self.n_agents != n_agents:
            problems.append(f"it holds {self.n_agents} agents, the model has {n_agents}")
        if self.obs_shape != observation_space.shape:
            problems.append(f"its observations have shape {self.obs_shape}, the model's {observation_space.shape}")
        if self.action_space != action_space:
            problems.append(f"its actions are {self.action_space}, the model's {action_space}")
        if self.state_dim != state_dim:
            problems.append(f"it stores a global state of size {self.state_dim}, the model's buffer {state_dim}")
        if self.n_sub_policies != n_sub_policies:
            problems.append(f"it keeps {self.n_sub_policies} sub-policies per agent, the model has {n_sub_policies}")
        if n_envs is not None and self.n_envs != n_envs:
            problems.append(f"it was filled by {self.n_envs} envs, the model steps {n_envs}")
        if problems:
            raise ValueError(
                f"{source} does not fit this model: " + "; ".join(problems) + ". Load the buffer saved with this "
                "model (same env, agents and options), or start with an empty one."
            )


def check_replay_buffer_fits(buffer: Any, model: Any, source: str = "This replay buffer") -> None:
    """Raise a clear error when ``buffer`` (for example one just loaded from a file) cannot serve ``model``.

    :param buffer: the replay buffer
    :param model: a MADDPG-family model (its spaces, replay buffer kwargs, ``n_sub_policies`` and, when it
        has an env, ``n_envs`` are read)
    :param source: what the message calls the buffer (a file name, say)
    """
    if not isinstance(buffer, MultiAgentReplayBuffer):
        raise ValueError(
            f"{source} holds a {type(buffer).__name__}, not a MultiAgentReplayBuffer: the algorithms sample "
            "per-agent rewards and terminations. Load a buffer saved by MADDPG or IDDPG."
        )
    buffer.check_fits(
        model.observation_space,
        model.action_space,
        (model.replay_buffer_kwargs or {}).get("state_dim"),
        getattr(model, "n_sub_policies", 1),
        model.n_envs if model.env is not None else None,
        source,
    )


#: Below this ratio of the team reward's mean magnitude to the agents', the team's return statistics
#: say nothing about the agents' reward scale (a zero-sum task: the agents' rewards cancel).
ZERO_SUM_RATIO = 1e-3


def check_reward_scale(team_rewards: np.ndarray, agent_rewards: np.ndarray) -> None:
    """Refuse VecNormalize's reward scaling where it would blow the agents' rewards up.

    VecNormalize divides by the std of the discounted *team* return, and the same scale is applied to
    every agent's reward. In a zero-sum task the team reward (the agents' mean) is about 0, its
    return std about 0, so the agents' rewards would be multiplied by up to ``1 / sqrt(epsilon)``
    and clipped to ``clip_reward``: training on signs alone.

    :param team_rewards: the sampled team rewards
    :param agent_rewards: the sampled ``(batch, n_agents)`` agents' rewards
    """
    agent_size = float(np.abs(agent_rewards).mean())
    if agent_size > 0 and float(np.abs(team_rewards).mean()) < ZERO_SUM_RATIO * agent_size:
        raise ValueError(
            "VecNormalize(norm_reward=True) scales every agent's reward by the std of the team's return, but here "
            "the team reward stays near 0 while the agents' rewards do not (a zero-sum task): the agents' "
            "rewards would be blown up to +-clip_reward. Use VecNormalize(..., norm_reward=False), or scale the "
            "rewards in the env."
        )
