"""Callbacks for multi-agent training."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecNormalize, sync_envs_normalization

#: The arrays SB3's ``EvalCallback`` writes in ``evaluations.npz``; a task metric may not take these names.
EVALUATIONS_KEYS = ("timesteps", "results", "ep_lengths", "successes")


class EpisodeSeeds(gym.Wrapper):
    """Reset episode ``k`` of an evaluation with seed ``first_seed + k``, as ``evaluate_agents`` does.

    Call :meth:`restart` before each evaluation: every evaluation then plays the same episodes,
    whatever the policy did in the previous one. A reset given its own seed keeps it.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.next_seed: int | None = None

    def restart(self, first_seed: int) -> None:
        self.next_seed = first_seed

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is None and self.next_seed is not None:
            seed, self.next_seed = self.next_seed, self.next_seed + 1
        return self.env.reset(seed=seed, options=options)


class MetricsEvalCallback(EvalCallback):
    """SB3's ``EvalCallback`` that also records the task metrics and ranks checkpoints by one of them.

    Every ``eval_freq`` calls it plays ``n_eval_episodes`` episodes with SB3's ``evaluate_policy``,
    as ``EvalCallback`` does (``VecNormalize`` statistics synced from the training env first, the
    return and length in ``evaluations.npz``, ``eval/mean_reward``, ``eval/success_rate``), and
    besides:

    - every metric the env reports in ``info["metrics"]`` at episode end (target reach,
      distances, collisions, ...) is logged as ``eval/<metric>`` and written to
      ``evaluations.npz`` under its name, one value per episode (``(n_evaluations,
      n_eval_episodes)``, like ``results``), so that rl-zoo3's ``all_plots -k <metric>`` plots it;
    - :attr:`history` keeps one row per evaluation: ``timesteps``, ``return`` (the mean team
      return), ``success_rate`` (where the env sets ``is_success``) and each metric's mean;
    - the best model is the one with the best ``best_metric`` (any key of a :attr:`history` row).

    :param eval_env: the evaluation env: an env id (rl-zoo3's ``callback:`` entries give their
        keywords as written in the YAML file, so the env comes as a string), a function that builds
        a (joint) env, a ``gym.Env``, or a ``VecEnv``. An id or a function is wrapped in SB3's
        ``Monitor`` and, where the training env has ``VecNormalize``, in a ``VecNormalize`` that
        takes the training statistics (``training=False``, raw rewards)
    :param eval_freq: evaluate every this many calls (env steps of one env; see ``EvalCallback``)
    :param n_eval_episodes: episodes per evaluation
    :param seed: with an env built here, episode ``k`` of every evaluation resets with seed
        ``seed + k`` (the episodes of :func:`~sb3_maddpg.common.evaluation.evaluate_agents` with
        this seed); with a ``VecEnv``, each evaluation's first reset is seeded ``seed`` (SB3's
        ``VecEnv.seed``). ``None``: no reseeding (``EvalCallback``'s behaviour)
    :param best_model_save_path: where to save the model each time ``best_metric`` improves on
        every earlier evaluation: a folder (``best_model.zip`` in it, as ``EvalCallback``) or a
        ``.zip`` path. Evaluate the saved model on other episodes for an unbiased figure
    :param best_metric: the key of a :attr:`history` row that ranks the evaluations
        (``"return"``: ``EvalCallback``'s mean reward)
    :param minimize: rank by the smallest ``best_metric`` (a distance) instead of the largest
    :param evaluate_at_start: evaluate once before the first step too, so that the curve starts
        at the untrained policy (``EvalCallback`` does not)
    :param log_path: the folder of ``evaluations.npz`` (``None``: not written)
    :param env_kwargs: keywords of ``gymnasium.make`` when ``eval_env`` is an id
    :param callback_on_new_best: called when the best model changes (``EvalCallback``'s)
    :param callback_after_eval: called after every evaluation
    :param deterministic: evaluate the deterministic actions
    :param render: render the evaluation episodes
    :param verbose: print each evaluation when 1
    :param warn: passed to ``evaluate_policy``
    :param n_episodes: an older name of ``n_eval_episodes``, kept for earlier code
    """

    def __init__(
        self,
        eval_env: str | Callable[[], gym.Env] | gym.Env | VecEnv,
        eval_freq: int = 2500,
        n_eval_episodes: int = 20,
        seed: int | None = 100_000,
        best_model_save_path: str | os.PathLike | None = None,
        best_metric: str = "return",
        minimize: bool = False,
        evaluate_at_start: bool = True,
        log_path: str | os.PathLike | None = None,
        env_kwargs: dict[str, Any] | None = None,
        callback_on_new_best: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
        deterministic: bool = True,
        render: bool = False,
        verbose: int = 0,
        warn: bool = True,
        n_episodes: int | None = None,
    ) -> None:
        self._seeded_envs: list[EpisodeSeeds] = []
        self._builds_env = not isinstance(eval_env, VecEnv)
        vec_env = eval_env if isinstance(eval_env, VecEnv) else self._build_env(eval_env, env_kwargs)
        self.best_model_file: str | None = None
        if best_model_save_path is not None:
            path = os.fspath(best_model_save_path)
            self.best_model_file = path if path.endswith(".zip") else os.path.join(path, "best_model.zip")
        super().__init__(
            vec_env,
            callback_on_new_best=callback_on_new_best,
            callback_after_eval=callback_after_eval,
            n_eval_episodes=n_episodes if n_episodes is not None else n_eval_episodes,
            eval_freq=eval_freq,
            log_path=None if log_path is None else os.fspath(log_path),
            best_model_save_path=None if self.best_model_file is None else os.path.dirname(self.best_model_file) or ".",
            deterministic=deterministic,
            render=render,
            verbose=verbose,
            warn=warn,
        )
        self.seed, self.best_metric, self.minimize = seed, best_metric, minimize
        self.evaluate_at_start = evaluate_at_start
        #: One row per evaluation: ``timesteps``, ``return``, ``success_rate`` and the metrics' means.
        self.history: list[dict[str, Any]] = []
        #: The best evaluation (a row of :attr:`history`), that of the saved model, once there is one
        #: (kept where there is a ``best_model_save_path`` or a ``callback_on_new_best``).
        self.best: dict[str, Any] | None = None
        #: Per metric, one list of per-episode final values per evaluation (``evaluations.npz``).
        self.evaluations_metrics: dict[str, list[list[float]]] = {}
        self._episode_metrics: dict[str, list[float]] = {}

    @property
    def n_episodes(self) -> int:
        """The older name of :attr:`n_eval_episodes`."""
        return self.n_eval_episodes

    def _build_env(self, eval_env: str | Callable[[], gym.Env] | gym.Env, env_kwargs: dict[str, Any] | None) -> VecEnv:
        if isinstance(eval_env, str):
            env = gym.make(eval_env, **(env_kwargs or {}))
        elif isinstance(eval_env, gym.Env):
            env = eval_env
        elif callable(eval_env):
            env = eval_env()
        else:
            raise TypeError(
                f"eval_env must be an env id, a function that builds an env, a gymnasium.Env or a VecEnv, "
                f"got {type(eval_env).__name__}."
            )
        seeded = EpisodeSeeds(env)
        self._seeded_envs.append(seeded)
        return DummyVecEnv([lambda: Monitor(seeded)])

    # -- EvalCallback's hooks ---------------------------------------------------------------------
    def _init_callback(self) -> None:
        if self._builds_env:
            self.eval_env = _like_training_normalization(self.training_env, self.eval_env)
        super()._init_callback()

    def _on_training_start(self) -> None:
        if self.evaluate_at_start and not self.history:
            self._evaluate()

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            return self._evaluate()
        return True

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        if locals_["done"]:
            for key, value in locals_["info"].get("metrics", {}).items():
                self._episode_metrics.setdefault(key, []).append(float(value))

    # -- one evaluation -----------------------------------------------------------------------------
    def _evaluate(self) -> bool:
        """Play the evaluation episodes, record them, keep the best model; ``False`` stops training."""
        if self.model.get_vec_normalize_env() is not None:
            sync_envs_normalization(self.training_env, self.eval_env)
        self._restart_seeds()
        self._is_success_buffer, self._episode_metrics = [], {}
        episode_rewards, episode_lengths = evaluate_policy(
            self.model,
            self.eval_env,
            n_eval_episodes=self.n_eval_episodes,
            render=self.render,
            deterministic=self.deterministic,
            return_episode_rewards=True,
            warn=self.warn,
            callback=self._log_success_callback,
        )
        summary = {"return": float(np.mean(episode_rewards))}
        if self._is_success_buffer:
            summary["success_rate"] = float(np.mean(self._is_success_buffer))
        summary.update({key: float(np.mean(values)) for key, values in self._episode_metrics.items()})
        self.history.append({"timesteps": self.num_timesteps, **summary})
        self.last_mean_reward = summary["return"]
        if self.log_path is not None:
            self._write_evaluations(episode_rewards, episode_lengths)
        self.logger.record("eval/mean_reward", summary["return"])
        self.logger.record("eval/mean_ep_length", float(np.mean(episode_lengths)))
        for key, value in summary.items():
            if key != "return":
                self.logger.record(f"eval/{key}", value)
        if self.verbose >= 1:
            print(f"Eval num_timesteps={self.num_timesteps}: " + ", ".join(f"{k}={v:.3f}" for k, v in summary.items()))
        self.logger.record("time/total_timesteps", self.num_timesteps, exclude="tensorboard")
        self.logger.dump(self.num_timesteps)

        continue_training = True
        ranks = self.best_model_file is not None or self.callback_on_new_best is not None
        if ranks and self._is_new_best(self.history[-1]):
            self.best = self.history[-1]
            self.best_mean_reward = max(self.best_mean_reward, summary["return"])
            if self.best_model_file is not None:
                self.model.save(self.best_model_file)
            if self.callback_on_new_best is not None:
                continue_training = self.callback_on_new_best.on_step()
        if self.callback is not None:
            continue_training = continue_training and self._on_event()
        return continue_training

    def _restart_seeds(self) -> None:
        if self.seed is None:
            return
        if self._seeded_envs:
            for env in self._seeded_envs:
                env.restart(self.seed)
        else:
            self.eval_env.seed(self.seed)

    def _write_evaluations(self, episode_rewards: list[float], episode_lengths: list[int]) -> None:
        self.evaluations_timesteps.append(self.num_timesteps)
        self.evaluations_results.append(episode_rewards)
        self.evaluations_length.append(episode_lengths)
        arrays: dict[str, Any] = {}
        if self._is_success_buffer:
            self.evaluations_successes.append(self._is_success_buffer)
            arrays["successes"] = self.evaluations_successes
        for key, values in self._episode_metrics.items():
            if key in EVALUATIONS_KEYS:
                raise ValueError(f"The env's metric {key!r} has the name of an evaluations.npz array: rename it.")
            self.evaluations_metrics.setdefault(key, []).append(values)
        np.savez(
            self.log_path,
            timesteps=self.evaluations_timesteps,
            results=self.evaluations_results,
            ep_lengths=self.evaluations_length,
            **arrays,
            **self.evaluations_metrics,
        )

    def _is_new_best(self, evaluation: dict[str, Any]) -> bool:
        if self.best_metric not in evaluation:
            raise KeyError(
                f"best_metric={self.best_metric!r} is not among the evaluation's metrics {sorted(evaluation)}: "
                "pass one of them."
            )
        sign = -1.0 if self.minimize else 1.0
        return self.best is None or sign * evaluation[self.best_metric] > sign * self.best[self.best_metric]


def _like_training_normalization(training_env: VecEnv, eval_env: VecEnv) -> VecEnv:
    """Wrap ``eval_env`` like ``training_env`` where that has ``VecNormalize``, so that SB3 can sync the statistics.

    ``sync_envs_normalization`` walks both wrapper chains side by side; an env built from an id has
    none, so it gets one ``VecNormalize`` (not training, raw rewards) per layer of the training env.
    """
    layers = []
    env = training_env
    while isinstance(env, VecEnvWrapper):
        layers.append(env)
        env = env.venv
    if not any(isinstance(layer, VecNormalize) for layer in layers):
        return eval_env  # nothing to sync
    for layer in reversed(layers):
        if not isinstance(layer, VecNormalize):
            raise ValueError(
                f"The training env is wrapped in {type(layer).__name__}, which MetricsEvalCallback cannot copy onto "
                "the evaluation env it builds: pass eval_env as a VecEnv wrapped the same way."
            )
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
    return eval_env
