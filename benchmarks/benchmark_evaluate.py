"""Evaluate one run of ``benchmark.py`` (its final model, or a random policy) and read its learning curves.

``benchmark.py`` runs this in a process of its own after each training run (so that ``--jobs``
evaluations run side by side)::

    python benchmarks/benchmark_evaluate.py RUN_DIR --algo maddpg --env sb3_maddpg/SimpleSpread-v0
    python benchmarks/benchmark_evaluate.py RUN_DIR --algo random --env sb3_maddpg/SimpleSpread-v0

The final model (``RUN_DIR/logs/<algo>/<env>_1/<env>.zip``, not a selected checkpoint) acts
deterministically on ``--episodes`` episodes whose resets are seeded ``--episode-seed`` on, in the
env its run trained on (the ``env_kwargs`` of the run's ``config.yml``), under ``VecNormalize`` with
the run's final statistics (its ``vecnormalize.json``) where the entry normalises. The random
policy (uniform joint actions, seed 0) faces the same episodes, in the env of ``--algo-of-env``'s
YAML entry. Metrics: ``evaluate_agents``' summary (the return, each team's return, the task's
metrics at the last step) and ``is_success`` where the env reports one.

It writes ``RUN_DIR/curves.csv`` (the run's learning curves, tidy: ``source, steps, metric,
value``; ``monitor``: the training episodes of rl-zoo3's monitor files, averaged in ``--curve-points``
bins of env steps; ``eval``: rl-zoo3's ``--eval-freq`` evaluations, ``evaluations.npz``) and then
``RUN_DIR/evaluation.json``, both atomically.
"""

from __future__ import annotations

import argparse
import json
import pathlib
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import torch as th
import yaml
from _common import dashed, write_text_atomically
from stable_baselines3.common.monitor import load_results
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_maddpg  # noqa: F401  (registers the env ids)
from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents
from sb3_maddpg.common.persistence.normalization import read_vec_normalize
from sb3_maddpg.zoo.registration import ZOO_ALGOS, hyperparams_file

#: The learning-curve arrays of rl-zoo3's ``evaluations.npz`` under the names of the final evaluation.
EVALUATION_NAMES = {"results": "return", "ep_lengths": "episode_length", "successes": "is_success"}


class _ConfigLoader(yaml.SafeLoader):
    """A safe YAML loader that also reads the ``OrderedDict`` rl-zoo3 writes in a run's ``config.yml``."""


_ConfigLoader.add_constructor(
    "tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
    lambda loader, node: dict(loader.construct_sequence(node.value[0], deep=True)),
)


def run_folder(run_dir: pathlib.Path, algo: str, env_id: str) -> pathlib.Path:
    """rl-zoo3's folder of the run's experiment (the first under ``RUN_DIR/logs``: each run has its own)."""
    return run_dir / "logs" / algo / f"{dashed(env_id)}_1"


def run_env_kwargs(folder: pathlib.Path, env_id: str) -> dict[str, Any]:
    """The ``env_kwargs`` the run trained with (its ``config.yml``: the YAML entry with ``-params`` over it)."""
    config = yaml.load((folder / dashed(env_id) / "config.yml").read_text(), Loader=_ConfigLoader)
    return dict(config.get("env_kwargs") or {})


def entry_env_kwargs(algo: str, env_id: str) -> dict[str, Any]:
    """The ``env_kwargs`` of ``algo``'s packaged YAML entry for ``env_id``."""
    entry = yaml.safe_load(hyperparams_file(algo).read_text()).get(env_id, {})
    return dict(entry.get("env_kwargs") or {})


class SuccessRecorder(gym.Wrapper):
    """Keeps ``info["is_success"]`` of each episode's last step (where the env reports one)."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.successes: list[float] = []

    def step(self, action: Any) -> tuple:
        obs, reward, terminated, truncated, info = self.env.step(action)
        if (terminated or truncated) and "is_success" in info:
            self.successes.append(float(info["is_success"]))
        return obs, reward, terminated, truncated, info


def evaluate(policy: Any, env: SuccessRecorder, episodes: int, episode_seed: int, vec_normalize: Any = None) -> dict:
    """``evaluate_agents``' summary over the episodes, with ``is_success`` where the env has it."""
    summary = evaluate_agents(policy, env, episodes, seed=episode_seed, vec_normalize=vec_normalize).summary()
    if len(env.successes) == episodes:
        summary["is_success"] = float(np.mean(env.successes))
    return summary


def model_path(run_dir: pathlib.Path, algo: str, env_id: str) -> pathlib.Path:
    """The run's final model (rl-zoo3 saves it as ``<env>.zip`` in the experiment's folder)."""
    return run_folder(run_dir, algo, env_id) / f"{dashed(env_id)}.zip"


def run_statistics(run_dir: pathlib.Path, algo: str, env_id: str, env: gym.Env) -> VecNormalize | None:
    """The run's final ``VecNormalize`` statistics around ``env`` (``None`` where its entry does not normalise)."""
    statistics = run_folder(run_dir, algo, env_id) / dashed(env_id) / "vecnormalize.json"
    return read_vec_normalize(statistics, DummyVecEnv([lambda: env])) if statistics.exists() else None


def evaluate_model(run_dir: pathlib.Path, algo: str, env_id: str, episodes: int, episode_seed: int) -> dict:
    """The final model's metrics, steps and updates, in the env and under the statistics of its run."""
    model = ZOO_ALGOS[algo].load(model_path(run_dir, algo, env_id), device="cpu")
    env_kwargs = run_env_kwargs(run_folder(run_dir, algo, env_id), env_id)
    env = SuccessRecorder(gym.make(env_id, **env_kwargs))
    metrics = evaluate(model, env, episodes, episode_seed, run_statistics(run_dir, algo, env_id, env))
    return {"steps": model.num_timesteps, "updates": model._n_updates, "env_kwargs": env_kwargs, "metrics": metrics}


def evaluate_random(env_id: str, env_kwargs: dict[str, Any], episodes: int, episode_seed: int) -> dict:
    """A uniform random policy (seed 0) on the same episodes."""
    env = SuccessRecorder(gym.make(env_id, **env_kwargs))
    metrics = evaluate(RandomPolicy(env.action_space, 0), env, episodes, episode_seed)
    return {"steps": 0, "updates": 0, "env_kwargs": env_kwargs, "metrics": metrics}


def monitor_curves(folder: pathlib.Path, points: int, budget: int) -> pd.DataFrame:
    """The training episodes of the monitor files: each column's mean in ``points`` equal bins of the ``budget``'s
    env steps (an episode counts at the step it ended; ``steps`` is the bin's end, the same for every seed)."""
    episodes = load_results(str(folder)).sort_values("t")
    if episodes.empty:
        return pd.DataFrame(columns=["source", "steps", "metric", "value"])
    steps = episodes["l"].cumsum()
    edges = np.linspace(0, max(budget, steps.iloc[-1]), points + 1)
    bins = np.clip(np.searchsorted(edges, steps, side="left"), 1, points)
    columns = [name for name in episodes.columns if name not in ("l", "t", "index")]
    values = episodes[columns].astype(float).rename(columns={"r": "return"})
    curves = values.groupby(edges[bins].round().astype(int)).mean()
    curves.index.name = "steps"
    tidy = curves.reset_index().melt(id_vars="steps", var_name="metric", value_name="value").dropna()
    return tidy.assign(source="monitor")[["source", "steps", "metric", "value"]]


def evaluation_curves(folder: pathlib.Path) -> pd.DataFrame:
    """rl-zoo3's learning-curve evaluations (``evaluations.npz``): the mean over each evaluation's episodes."""
    path = folder / "evaluations.npz"
    rows = []
    if path.exists():
        with np.load(path) as data:
            for key in (key for key in data.files if key != "timesteps" and data[key].size):
                means = data[key].reshape(len(data["timesteps"]), -1).astype(float).mean(axis=1)
                name = EVALUATION_NAMES.get(key, key)
                rows += [("eval", int(step), name, mean) for step, mean in zip(data["timesteps"], means, strict=True)]
    return pd.DataFrame(rows, columns=["source", "steps", "metric", "value"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=pathlib.Path)
    parser.add_argument("--algo", required=True, help="the run's algorithm, or random")
    parser.add_argument("--env", required=True)
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--episode-seed", type=int, default=10_000)
    parser.add_argument("--curve-points", type=int, default=50)
    parser.add_argument("--algo-of-env", default="maddpg", help="random: whose YAML entry's env_kwargs to use")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    if args.algo == "random":
        kwargs = entry_env_kwargs(args.algo_of_env, args.env)
        result = evaluate_random(args.env, kwargs, args.episodes, args.episode_seed)
        curves = pd.DataFrame(columns=["source", "steps", "metric", "value"])
    else:
        result = evaluate_model(args.run_dir, args.algo, args.env, args.episodes, args.episode_seed)
        folder = run_folder(args.run_dir, args.algo, args.env)
        training = monitor_curves(folder, args.curve_points, result["steps"])
        curves = pd.concat([training, evaluation_curves(folder)])
    write_text_atomically(args.run_dir / "curves.csv", curves.to_csv(index=False))
    write_text_atomically(args.run_dir / "evaluation.json", json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
