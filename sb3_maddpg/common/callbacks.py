"""Callbacks for multi-agent training."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback

from sb3_maddpg.common.evaluation import evaluate_agents


class MetricsEvalCallback(BaseCallback):
    """Evaluate the task metrics every ``eval_freq`` steps and keep the learning curve.

    Unlike SB3's ``EvalCallback`` it records every metric the env reports at episode end
    (target reach, distances, collisions, ...) as ``eval/<metric>``, and keeps the history in
    :attr:`history` for plotting.

    :param make_env: builds the (non-vectorised) joint evaluation env
    :param eval_freq: evaluate every this many calls (env steps of one env)
    :param n_episodes: episodes per evaluation
    :param seed: the first evaluation episode's reset seed (the same episodes every time)
    :param verbose: print each evaluation when 1
    """

    def __init__(
        self,
        make_env: Callable[[], gym.Env],
        eval_freq: int = 2500,
        n_episodes: int = 20,
        seed: int = 100_000,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.env = make_env()
        self.eval_freq, self.n_episodes, self.seed = eval_freq, n_episodes, seed
        self.history: list[dict[str, Any]] = []

    def _evaluate(self) -> None:
        summary = evaluate_agents(self.model, self.env, self.n_episodes, seed=self.seed).summary()
        self.history.append({"timesteps": self.num_timesteps, **summary})
        for key, value in summary.items():
            self.logger.record(f"eval/{key}", value)
        if self.verbose:
            print(f"step {self.num_timesteps}: " + ", ".join(f"{k}={v:.3f}" for k, v in summary.items()))

    def _on_training_start(self) -> None:
        if not self.history:
            self._evaluate()

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            self._evaluate()
        return True
