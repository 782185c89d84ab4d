"""Callbacks for multi-agent training."""

from __future__ import annotations

import os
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
    :param best_model_save_path: where to save the model (``.zip``) each time ``best_metric``
        improves on every earlier evaluation, as SB3's ``EvalCallback`` saves ``best_model``;
        evaluate the saved model on other episodes than these for an unbiased figure
    :param best_metric: the metric that ranks the evaluations (a key of their summary)
    :param minimize: rank by the smallest ``best_metric`` (a distance) instead of the largest
    :param verbose: print each evaluation when 1
    """

    def __init__(
        self,
        make_env: Callable[[], gym.Env],
        eval_freq: int = 2500,
        n_episodes: int = 20,
        seed: int = 100_000,
        best_model_save_path: str | os.PathLike | None = None,
        best_metric: str = "return",
        minimize: bool = False,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.env = make_env()
        self.eval_freq, self.n_episodes, self.seed = eval_freq, n_episodes, seed
        self.best_model_save_path, self.best_metric, self.minimize = best_model_save_path, best_metric, minimize
        self.history: list[dict[str, Any]] = []
        #: The evaluation (a row of :attr:`history`) of the saved best model, once there is one.
        self.best: dict[str, Any] | None = None

    def _evaluate(self) -> None:
        summary = evaluate_agents(self.model, self.env, self.n_episodes, seed=self.seed).summary()
        self.history.append({"timesteps": self.num_timesteps, **summary})
        if self.best_model_save_path is not None:
            self._keep_if_best(self.history[-1])
        for key, value in summary.items():
            self.logger.record(f"eval/{key}", value)
        if self.verbose:
            print(f"step {self.num_timesteps}: " + ", ".join(f"{k}={v:.3f}" for k, v in summary.items()))

    def _keep_if_best(self, evaluation: dict[str, Any]) -> None:
        if self.best_metric not in evaluation:
            raise KeyError(
                f"best_metric={self.best_metric!r} is not among the evaluation's metrics {sorted(evaluation)}: "
                "pass one of them."
            )
        sign = -1.0 if self.minimize else 1.0
        if self.best is None or sign * evaluation[self.best_metric] > sign * self.best[self.best_metric]:
            self.best = evaluation
            self.model.save(self.best_model_save_path)

    def _on_training_start(self) -> None:
        if not self.history:
            self._evaluate()

    def _on_step(self) -> bool:
        if self.n_calls % self.eval_freq == 0:
            self._evaluate()
        return True
