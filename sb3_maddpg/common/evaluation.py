"""Evaluate multi-agent policies on the paper's metrics, beside a random-policy reference."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecNormalize


class RandomPolicy:
    """Uniform random joint actions, with SB3's ``predict`` signature (the reference policy).

    :param action_space: the joint action space
    :param seed: seed of the action sampler
    """

    def __init__(self, action_space: gym.Space, seed: int | None = None) -> None:
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(
        self, observation: np.ndarray, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ):
        return self.action_space.sample(), state


@dataclass
class EvaluationResult:
    """What :func:`evaluate_agents` measured over its episodes.

    :param episode_returns: team return (the joint env's scalar reward summed) per episode
    :param agent_returns: ``(episodes, n_agents)`` each agent's return
    :param final_metrics: each task metric at the last step of every episode
    :param episode_lengths: steps per episode
    :param team_returns: each team's return per episode (``info["team_episode_returns"]`` of a
        :class:`~sb3_maddpg.envs.JointEnv`: the mean or sum over the team's agents)
    """

    episode_returns: np.ndarray
    agent_returns: np.ndarray
    final_metrics: dict[str, np.ndarray] = field(default_factory=dict)
    episode_lengths: np.ndarray = field(default_factory=lambda: np.zeros(0))
    team_returns: dict[str, np.ndarray] = field(default_factory=dict)

    def mean(self, metric: str) -> float:
        return float(np.mean(self.final_metrics[metric]))

    def summary(self) -> dict[str, float]:
        """Means over episodes: the return, each team's return (``return/<team>``, envs of several teams)
        and every final metric."""
        out = {"return": float(np.mean(self.episode_returns))}
        if len(self.team_returns) > 1:
            out.update({f"return/{team}": float(np.mean(values)) for team, values in self.team_returns.items()})
        out.update({key: float(np.mean(values)) for key, values in self.final_metrics.items()})
        return out


def evaluate_agents(
    model: Any,
    env: gym.Env | Callable[[], gym.Env],
    n_episodes: int = 100,
    seed: int = 0,
    deterministic: bool = True,
    vec_normalize: VecNormalize | None = None,
) -> EvaluationResult:
    """Run ``n_episodes`` on a joint env (not vectorised) and collect returns and metrics.

    Episode ``k`` resets with seed ``seed + k``, so two policies evaluated with the same seed
    face the same start states. A model trained under ``VecNormalize(norm_obs=True)`` sees the
    observations normalised with its training statistics (frozen: evaluation does not update
    them), as SB3's ``EvalCallback`` arranges with ``sync_envs_normalization``; rewards, returns
    and metrics stay the env's own.

    :param model: anything with SB3's ``predict`` (a model, :class:`RandomPolicy`); it gets
        ``episode_start`` on each episode's first step, so an ensemble draws new sub-policies there
    :param env: a joint env, or a function that builds one
    :param n_episodes: number of episodes
    :param seed: seed of the first episode's reset
    :param deterministic: use the deterministic action (no exploration noise or sampling)
    :param vec_normalize: the observation statistics to act with; by default the model's own
        (``model.get_vec_normalize_env()``), if it was trained under a ``VecNormalize``
    """
    env = env() if callable(env) and not isinstance(env, gym.Env) else env
    if vec_normalize is None and hasattr(model, "get_vec_normalize_env"):
        vec_normalize = model.get_vec_normalize_env()
    normalize = vec_normalize.normalize_obs if vec_normalize is not None and vec_normalize.norm_obs else None
    returns, agent_returns, lengths = [], [], []
    metrics: dict[str, list[float]] = {}
    team_returns: dict[str, list[float]] = {}
    for episode in range(n_episodes):
        obs, info = env.reset(seed=seed + episode)
        done, total, length, agent_total = False, 0.0, 0, 0.0
        while not done:
            # episode_start, as SB3's evaluate_policy passes it: a policy ensemble redraws its sub-policies.
            policy_obs = obs if normalize is None else normalize(obs)
            action, _ = model.predict(policy_obs, episode_start=np.array([length == 0]), deterministic=deterministic)
            obs, reward, terminated, truncated, info = env.step(action)
            total, length = total + float(reward), length + 1
            agent_total = agent_total + info.get("agent_rewards", 0.0)
            done = terminated or truncated
        returns.append(total)
        lengths.append(length)
        agent_returns.append(np.asarray(agent_total, dtype=np.float64))
        for key, value in info.get("metrics", {}).items():
            metrics.setdefault(key, []).append(float(value))
        for team, value in info.get("team_episode_returns", {}).items():
            team_returns.setdefault(team, []).append(float(value))
    return EvaluationResult(
        episode_returns=np.asarray(returns),
        agent_returns=np.stack(agent_returns),
        final_metrics={key: np.asarray(values) for key, values in metrics.items()},
        episode_lengths=np.asarray(lengths),
        team_returns={team: np.asarray(values) for team, values in team_returns.items()},
    )
