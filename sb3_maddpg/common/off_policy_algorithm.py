"""The multi-agent parts of the training loop, on top of SB3's ``OffPolicyAlgorithm``.

:class:`~sb3_maddpg.MADDPG` (and so IDDPG and MATD3) subclasses :class:`MultiAgentOffPolicyAlgorithm`,
as SB3's TD3 subclasses ``OffPolicyAlgorithm``. It adds what a joint env asks of the loop, and
nothing of the update:

- the agents' spec, read from the env (:class:`~sb3_maddpg.envs.AgentSpec`); the replay buffer, made once with it;
- each agent's return and the task metrics in the rollout logs;
- a NaN or inf guard where transitions reach the replay buffer, which is given each step's per-agent arrays;
- the rollout's action selection without ``predict``'s per-step checks; with policy ensembles, the
  sub-policy each agent acts with, drawn at every episode start;
- ``save`` and ``load`` through :mod:`~sb3_maddpg.common.persistence` (atomic, plain data, no code run from a file).
"""

from __future__ import annotations

import io
import math
import pathlib
from collections import deque
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback
from stable_baselines3.common.utils import safe_mean
from stable_baselines3.common.vec_env import VecEnv

from sb3_maddpg.common import persistence
from sb3_maddpg.common.buffers import MultiAgentReplayBuffer
from sb3_maddpg.common.ensembles import as_sub_policy_indices, draw_sub_policies, team_index
from sb3_maddpg.common.env_wrapping import as_joint_env, leave_out_unused_state
from sb3_maddpg.common.noise import BatchedNormalActionNoise, vectorized_action_noise
from sb3_maddpg.common.persistence.model_files import (
    SavedAttributes,
    check_agent_spec,
    excluded_attributes,
    read_model_members,
    register_algorithm,
)
from sb3_maddpg.common.persistence.replay_buffers import read_replay_buffer_into, write_replay_buffer
from sb3_maddpg.common.schedules import ExponentialSchedule
from sb3_maddpg.common.validation import check_buffer_spaces, check_loaded_settings
from sb3_maddpg.common.vec_env import BatchedInfos
from sb3_maddpg.envs.joint_env import AgentSpec


class MultiAgentOffPolicyAlgorithm(OffPolicyAlgorithm):
    """SB3's ``OffPolicyAlgorithm`` for joint envs: observations ``(N, obs_dim)``, one action per agent.

    A subclass sets ``agent_spec`` (in ``_setup_model``), ``n_sub_policies`` and
    ``sub_policy_per_team``; its policy acts with ``policy.sub_policy_indices`` (see
    :meth:`_prepare_policy_to_act`). The parameters are SB3's ``OffPolicyAlgorithm``'s.
    """

    agent_spec: AgentSpec | None
    n_sub_policies: int = 1
    sub_policy_per_team: bool = False
    # Ensembles: the sub-policies acting in the training envs, and those predict() uses (not saved).
    _rollout_sub_policies: np.ndarray | None = None
    _drawn_sub_policies: np.ndarray | None = None
    _fixed_sub_policies: np.ndarray | None = None
    #: What ``save`` leaves out and the value classes a saved file may hold (one declaration per class,
    #: read by ``_excluded_save_params`` and by the loader's allowlist; see :mod:`~sb3_maddpg.common.persistence`).
    saved_attributes: ClassVar[SavedAttributes] = SavedAttributes(
        excluded=("agent_ep_info_buffer", "_rollout_sub_policies", "_drawn_sub_policies", "_fixed_sub_policies"),
        value_classes=(BatchedNormalActionNoise, ExponentialSchedule),  # action_noise, learning_rate="exp_..."
    )

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        register_algorithm(cls)  # resume() finds it by name; its saved_attributes' value classes load

    # -- the env ----------------------------------------------------------------------------------
    @staticmethod
    def _agent_spec_of(env: Any) -> AgentSpec | None:
        """The spec a (vectorised) joint env declares, or ``None`` for an env without one."""
        try:
            return env.get_attr("agent_spec", indices=[0])[0]
        except AttributeError:
            return None

    @staticmethod
    def _wrap_env(env: GymEnv, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's wrapping, once a PettingZoo env is in a ``JointEnv`` (:mod:`~sb3_maddpg.common.env_wrapping`)."""
        return OffPolicyAlgorithm._wrap_env(as_joint_env(env), verbose, monitor_wrapper)

    def _setup_model(self) -> None:
        env_spec = self._agent_spec_of(self.env) if self.env is not None else None
        check_agent_spec(self.agent_spec, env_spec)
        self.agent_spec = (
            self.agent_spec or env_spec or AgentSpec.from_spaces(self.observation_space, self.action_space)
        )
        self.policy_kwargs = {**self.policy_kwargs, "agent_spec": self.agent_spec, **self._algorithm_policy_kwargs()}
        self._setup_replay_buffer_kwargs()
        n_agents = self.agent_spec.n_agents
        check_buffer_spaces(self.observation_space, self.action_space, self.replay_buffer_kwargs, n_agents)
        # SB3's OffPolicyAlgorithm._setup_model, except that the replay buffer is made once the env is known: a
        # model without one (loaded to predict) stores nothing, and _setup_learn makes it when it is trained.
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        if self.replay_buffer is None and self.env is not None:
            self.replay_buffer = self._make_replay_buffer()
        self.policy = self.policy_class(
            self.observation_space, self.action_space, self.lr_schedule, **self.policy_kwargs
        ).to(self.device)
        self._convert_train_freq()
        leave_out_unused_state(self.env, getattr(self.policy, "uses_state", True))

    def _algorithm_policy_kwargs(self) -> dict[str, Any]:
        """Policy keyword arguments the algorithm sets (none here)."""
        return {}

    def _make_replay_buffer(self) -> ReplayBuffer:
        """The replay buffer of ``replay_buffer_class`` for ``n_envs`` envs, as SB3 makes it."""
        return self.replay_buffer_class(
            self.buffer_size,
            self.observation_space,
            self.action_space,
            device=self.device,
            n_envs=self.n_envs,
            optimize_memory_usage=self.optimize_memory_usage,
            **self.replay_buffer_kwargs,
        )

    def _setup_replay_buffer_kwargs(self) -> None:
        """A :class:`~sb3_maddpg.MultiAgentReplayBuffer` by default (the constructor's checks refuse other classes),
        told to keep what the algorithm samples: the acting sub-policies (ensembles) and the env's state (critics
        that read it)."""
        if self.replay_buffer_class is None:
            self.replay_buffer_class = MultiAgentReplayBuffer
        if self.n_sub_policies > 1:
            self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_sub_policies": self.n_sub_policies}
        if self.policy_class.critic_uses_state(self.agent_spec, self.policy_kwargs.get("critic_input", "auto")):
            self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "state_dim": self.agent_spec.state_dim}

    # -- rollouts and logs -----------------------------------------------------------------------
    def _setup_learn(
        self,
        total_timesteps: int,
        callback: MaybeCallback = None,
        reset_num_timesteps: bool = True,
        tb_log_name: str = "run",
        progress_bar: bool = False,
    ):
        if reset_num_timesteps or not hasattr(self, "agent_ep_info_buffer"):
            self.agent_ep_info_buffer: deque[dict[str, Any]] = deque(maxlen=self._stats_window_size)
        if self.replay_buffer is None and self.env is not None:  # a model made or loaded without an env
            self.replay_buffer = self._make_replay_buffer()
        if self.action_noise is not None and self.env is not None:  # before SB3 wraps it, one call per env
            self.action_noise = vectorized_action_noise(self.action_noise, self.env.num_envs)
        result = super()._setup_learn(total_timesteps, callback, reset_num_timesteps, tb_log_name, progress_bar)
        rollout = self._rollout_sub_policies
        if self.n_sub_policies > 1 and (reset_num_timesteps or rollout is None or len(rollout) != self.n_envs):
            self._rollout_sub_policies = self._draw_sub_policies(self.n_envs)
        return result

    def _update_info_buffer(self, infos: list[dict[str, Any]], dones: np.ndarray | None = None) -> None:
        super()._update_info_buffer(infos, dones)
        for info in infos:
            if "agent_episode_returns" in info:
                self.agent_ep_info_buffer.append(
                    {"returns": info["agent_episode_returns"], "metrics": info.get("metrics", {})}
                )

    def _record_per_agent(self, key: str, total: th.Tensor, per_agent: th.Tensor) -> None:
        """Log ``key`` (``total``) and ``key/<agent>`` for every agent (``per_agent``, ``(N,)``)."""
        self.logger.record(key, total.item())
        for name, value in zip(self.agent_spec.names, per_agent.tolist(), strict=True):
            self.logger.record(f"{key}/{name}", value)

    def dump_logs(self) -> None:
        if getattr(self, "agent_ep_info_buffer", None):
            returns = np.mean([ep["returns"] for ep in self.agent_ep_info_buffer], axis=0)
            for name, value in zip(self.agent_spec.names, returns, strict=True):
                self.logger.record(f"rollout/ep_rew_mean/{name}", float(value))
            for key in self.agent_ep_info_buffer[-1]["metrics"]:
                values = [ep["metrics"][key] for ep in self.agent_ep_info_buffer if key in ep["metrics"]]
                self.logger.record(f"rollout/{key}", safe_mean(values))
        super().dump_logs()

    def _store_transition(self, replay_buffer, buffer_action, new_obs, reward, dones, infos) -> None:
        # One reduction per step: a NaN or inf anywhere makes the sum non-finite (then find the agent).
        if not math.isfinite(float(new_obs.sum()) + float(reward.sum())) and not (
            np.isfinite(new_obs).all() and np.isfinite(reward).all()
        ):
            agent_has_nan = ~np.isfinite(new_obs).all(axis=(0, 2))
            which = np.nonzero(agent_has_nan)[0]
            culprit = f"agent {self.agent_spec.names[which[0]]!r}" if len(which) else "the team reward"
            raise ValueError(
                f"A NaN or inf reached the learner from {culprit}. Fix the env, or find the step with "
                "stable_baselines3.common.vec_env.VecCheckNan."
            )
        # SB3's _store_transition, giving add what the multi-agent buffer takes besides (sub-policies, arrays).
        vec_normalize = self._vec_normalize_env
        if vec_normalize is not None:
            new_obs_, reward_ = vec_normalize.get_original_obs(), vec_normalize.get_original_reward()
        else:
            self._last_original_obs, new_obs_, reward_ = self._last_obs, new_obs, reward
        next_obs = new_obs_.copy()  # the observations go on to the next step: the terminal ones go here only
        for i in np.flatnonzero(dones):
            if infos[i].get("terminal_observation") is not None:
                next_obs[i] = infos[i]["terminal_observation"]
                if vec_normalize is not None:  # VecNormalize normalised the terminal observation
                    next_obs[i] = vec_normalize.unnormalize_obs(next_obs[i, :])
        sub_policies = self._rollout_sub_policies if self.n_sub_policies > 1 else None
        arrays = infos.arrays if isinstance(infos, BatchedInfos) else None  # any other VecEnv: read dict by dict
        replay_buffer.add(self._last_original_obs, next_obs, buffer_action, reward_, dones, infos, sub_policies, arrays)
        self._last_obs = new_obs
        if vec_normalize is not None:
            self._last_original_obs = new_obs_
        if self.n_sub_policies > 1 and dones.any():
            # An episode ended: each of its agents draws the sub-policy of the next episode.
            self._rollout_sub_policies = self._rollout_sub_policies.copy()
            self._rollout_sub_policies[dones] = self._draw_sub_policies(int(dones.sum()))

    # -- policy ensembles -----------------------------------------------------------------------
    def _draw_sub_policies(self, n_rows: int) -> np.ndarray:
        teams = team_index(self.agent_spec.teams) if self.sub_policy_per_team else None
        return draw_sub_policies(n_rows, self.n_sub_policies, self.agent_spec.n_agents, teams)

    def set_sub_policies(self, indices: int | list[int] | np.ndarray | None) -> None:
        """Choose the sub-policies :meth:`predict` acts with (policy ensembles).

        :param indices: an int (every agent uses that sub-policy), one index per agent ``(N,)``,
            or one row per observation ``(n_rows, N)``; ``None`` goes back to drawing: one
            draw per agent, redrawn for the rows where ``predict``'s ``episode_start`` is set
            (as ``evaluate_policy`` passes it)
        """
        if self.n_sub_policies == 1:
            raise ValueError("set_sub_policies needs a policy ensemble: create the model with n_sub_policies > 1.")
        n_agents = self.agent_spec.n_agents
        self._fixed_sub_policies = (
            None if indices is None else as_sub_policy_indices(indices, n_agents, self.n_sub_policies)
        )

    def _sub_policies_for_predict(
        self, observation: np.ndarray, episode_start: np.ndarray | None, sub_policies: Any
    ) -> np.ndarray:
        n_agents = self.agent_spec.n_agents
        if sub_policies is not None:
            return as_sub_policy_indices(sub_policies, n_agents, self.n_sub_policies)
        if self._fixed_sub_policies is not None:
            return self._fixed_sub_policies
        n_rows = observation.shape[0] if np.ndim(observation) == 3 else 1
        drawn = self._drawn_sub_policies
        if drawn is None or len(drawn) != n_rows:
            drawn = self._draw_sub_policies(n_rows)
        elif episode_start is not None and np.any(episode_start):
            starting = np.asarray(episode_start, dtype=bool).reshape(-1)
            drawn = drawn.copy()
            drawn[starting] = self._draw_sub_policies(int(starting.sum()))
        self._drawn_sub_policies = drawn
        return drawn

    # -- acting -----------------------------------------------------------------------------------
    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
        sub_policies: int | list[int] | np.ndarray | None = None,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """SB3's ``predict``; with policy ensembles each agent acts with one sub-policy.

        :param sub_policies: ensembles: the sub-policy of each agent for this call (an int, ``(N,)``
            or ``(n_rows, N)``); by default those of :meth:`set_sub_policies`, or drawn ones,
            redrawn where ``episode_start`` is set
        """
        indices = None
        if self.n_sub_policies > 1:
            indices = self._sub_policies_for_predict(observation, episode_start, sub_policies)
        elif sub_policies is not None:
            raise ValueError("sub_policies needs a policy ensemble: create the model with n_sub_policies > 1.")
        self._prepare_policy_to_act(indices)
        return super().predict(observation, state, episode_start, deterministic)

    def _sample_action(
        self, learning_starts: int, action_noise: ActionNoise | None = None, n_envs: int = 1
    ) -> tuple[np.ndarray, np.ndarray]:
        """SB3's exploration step (``OffPolicyAlgorithm._sample_action``) without ``predict``'s checks.

        The rollout's observations are the env's own, so the per-step conversions and checks of
        ``predict`` are skipped; the arithmetic is SB3's, in its order (the Box round trip
        ``scale_action(unscale_action(a))`` included), so a seed gives the same run.
        """
        if self.num_timesteps < learning_starts:
            return super()._sample_action(learning_starts, action_noise, n_envs)
        # SB3's collect_rollouts puts the policy in evaluation mode once per rollout, not per step.
        self._prepare_policy_to_act(self._rollout_sub_policies if self.n_sub_policies > 1 else None)
        policy = self.policy
        with th.no_grad():
            actions = policy._predict(th.as_tensor(self._last_obs, device=policy.device), deterministic=False)
        actions = actions.cpu().numpy().reshape((-1, *self.action_space.shape))
        if not isinstance(self.action_space, spaces.Box):
            return actions, actions
        scaled_action = policy.scale_action(policy.unscale_action(actions))
        if action_noise is not None:
            scaled_action = np.clip(scaled_action + action_noise(), -1, 1)
        return policy.unscale_action(scaled_action), scaled_action

    def _prepare_policy_to_act(self, sub_policies: np.ndarray | None) -> None:
        """What the policy acts with besides the observations: with ensembles, each agent's sub-policy."""
        if sub_policies is not None:
            self.policy.sub_policy_indices = th.as_tensor(sub_policies, device=self.policy.device)

    # -- saving -----------------------------------------------------------------------------------
    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), *excluded_attributes(type(self))]

    def save(
        self, path: str | pathlib.Path, exclude: list[str] | None = None, include: list[str] | None = None
    ) -> None:
        """Save the model atomically (a temporary file renamed into place: a crash never leaves a
        truncated file where a good checkpoint was), with plain-data forms of SB3's pickled entries
        so that :meth:`load` runs no code from the file (see :func:`sb3_maddpg.common.persistence.save`)."""
        persistence.save(self, path, exclude, include)

    def save_replay_buffer(self, path: str | pathlib.Path) -> None:
        """Save the replay buffer atomically as NumPy arrays and plain metadata (no pickle)."""
        write_replay_buffer(self.replay_buffer, path, self.num_timesteps)

    def load_replay_buffer(
        self,
        path: str | pathlib.Path,
        truncate_last_traj: bool = True,
        allow_pickle: bool | None = None,
        check_timesteps: bool = True,
    ) -> None:
        """Load a replay buffer saved by :meth:`save_replay_buffer`, running no code from the file.

        :param path: the file
        :param truncate_last_traj: SB3's option for ``HerReplayBuffer`` (unused here)
        :param allow_pickle: the opt-in to unpickle a buffer in SB3's pickle format (saved by SB3,
            or by sb3-maddpg before this format); ``None``: the environment variable
            ``SB3_MADDPG_ALLOW_PICKLE``
        :param check_timesteps: refuse a buffer saved at another step than this trained model's
            (as rl-zoo3's ``-i`` would load any ``replay_buffer.pkl`` beside a checkpoint)
        :raises ValueError: for a buffer of other spaces, agents, envs or options, or of another step
        """
        read_replay_buffer_into(self, path, allow_pickle, check_timesteps)

    def set_parameters(
        self,
        load_path_or_dict: str | pathlib.Path | io.BufferedIOBase | dict[str, dict],
        exact_match: bool = True,
        device: th.device | str = "auto",
    ) -> None:
        """SB3's ``set_parameters``; a file is read once, within the limits :meth:`load` applies
        (:mod:`~sb3_maddpg.common.persistence.files`), and SB3 reads those bytes, not the path again.

        :param load_path_or_dict: a saved model (path or file object), or SB3's dict of state dicts
        :param exact_match: SB3's: every parameter must be given
        :param device: SB3's: where the parameters go
        :raises ValueError: for a file above a limit or not a readable model zip, as :meth:`load`
        """
        if not isinstance(load_path_or_dict, dict):
            load_path_or_dict = io.BytesIO(read_model_members(load_path_or_dict)[0])
        super().set_parameters(load_path_or_dict, exact_match=exact_match, device=device)  # type: ignore[arg-type]

    @classmethod
    def load(  # type: ignore[override]
        cls,
        path: str | pathlib.Path | io.BufferedIOBase,
        env: GymEnv | None = None,
        device: th.device | str = "auto",
        custom_objects: dict[str, Any] | None = None,
        print_system_info: bool = False,
        force_reset: bool = True,
        allow_pickle: bool | None = None,
        **kwargs: Any,
    ):
        """SB3's ``load``, running no code from the file unless ``allow_pickle``.

        Every entry is rebuilt from its plain form; entries that have none (a custom callable or
        class, or any entry of a file saved before plain forms existed) are unpickled only with the
        opt-in, once. A model/env mismatch, a file of another algorithm or a corrupt file raises a
        clear ``ValueError``.

        :param allow_pickle: unpickle entries without a plain form (runs code from the file: only
            for files you trust); ``None``: the environment variable ``SB3_MADDPG_ALLOW_PICKLE``
        """
        return persistence.load(
            cls, path, env, device, custom_objects, print_system_info, force_reset, allow_pickle, **kwargs
        )

    @classmethod
    def _check_loaded_settings(cls, data: dict[str, Any], load_kwargs: dict[str, Any], source: str) -> None:
        """Refuse a file's settings (or ``load``'s keyword arguments) that this class would not accept.

        :param data: the file's entries (less those ``custom_objects`` replace)
        :param load_kwargs: the attributes ``load`` is asked to set
        :param source: the file, for messages
        """
        check_loaded_settings(cls, data, load_kwargs, source, f"{cls.__name__}.load")
