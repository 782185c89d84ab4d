"""Speaker-listener under changed hyperparameters: where the listener ends, at four checkpoints.

Trains MADDPG (or IDDPG) in the fast preset (or ``--preset paper``) with the given overrides
(JSON; ``policy_kwargs`` is merged into the preset's), and after each quarter of ``--timesteps`` evaluates 200
deterministic episodes (the same start states for every run) and prints one JSON line: the final
distance (mean and the 10/25/50/75/90 % quantiles), the on-target, touch and nearest-landmark
rates, the distance over the episodes where the target is the nearest landmark, the CPU
seconds and the gradient steps so far. ``--n-envs`` trains on that many batched worlds, ``--norm-obs``
under SB3's ``VecNormalize`` (observations only; the reports act with its statistics); tuning
runs report on other episodes than the final evaluations (``--episode-seed 100000``).

    python docs/results/notes/scripts/speaker_listener_sweep.py fast 160000 '{}'
    python docs/results/notes/scripts/speaker_listener_sweep.py td3 160000 \\
        '{"policy_kwargs": {"n_critics": 2}, "target_policy_noise": 0.2, "policy_delay": 2}'
    python docs/results/notes/scripts/speaker_listener_sweep.py paper_simplex 625000 \
        '{"policy_kwargs": {"simplex_actions": true}}' --preset paper
    python docs/results/notes/scripts/speaker_listener_sweep.py n32 832000 --n-envs 32 --seed 100 \
        --episode-seed 100000 \
        '{"batch_size": 1024, "train_freq": 1, "policy_delay": 2, "learning_rate": "lin_1e-3_1e-4",
          "policy_kwargs": {"net_arch": [128, 128], "n_critics": 2, "simplex_actions": true}}'
"""

from __future__ import annotations

import argparse
import json
import pathlib
import time

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecNormalize

import sb3_maddpg  # noqa: F401
from sb3_maddpg import IDDPG, MADDPG, make_vec_env
from sb3_maddpg.common.evaluation import evaluate_agents
from sb3_maddpg.zoo.presets import FAST_HYPERPARAMS, PAPER_HYPERPARAMS

ENV_ID = "sb3_maddpg/SimpleSpeakerListener-v0"


def report(name: str, model, timesteps: int, cpu_start: float, episode_seed: int = 10_000) -> dict:
    result = evaluate_agents(model, gym.make(ENV_ID), 200, seed=episode_seed)
    distance, nearest = result.final_metrics["target_distance"], result.final_metrics["target_nearest"] > 0
    return {
        "name": name,
        "at": timesteps,
        "cpu_s": round(time.process_time() - cpu_start),
        "updates": model._n_updates,
        "dist": round(float(distance.mean()), 3),
        "touched": result.mean("target_touched"),
        "touched_ever": result.mean("target_touched_ever"),
        "reached": result.mean("target_reached"),
        "nearest": result.mean("target_nearest"),
        "dist_when_nearest": round(float(distance[nearest].mean()), 3) if nearest.any() else None,
        "q": [round(float(x), 3) for x in np.quantile(distance, [0.1, 0.25, 0.5, 0.75, 0.9])],
    }


class CheckpointReports(BaseCallback):
    """Prints :func:`report` at each checkpoint of one ``learn`` call (so schedules run over the whole budget);
    with several envs, at the first step that reaches it."""

    def __init__(self, name: str, checkpoints: set[int], cpu_start: float, episode_seed: int) -> None:
        super().__init__()
        self.name, self.checkpoints, self.cpu_start = name, sorted(checkpoints), cpu_start
        self.episode_seed = episode_seed

    def _on_step(self) -> bool:
        if self.checkpoints and self.num_timesteps >= self.checkpoints[0]:
            self.checkpoints.pop(0)
            line = report(self.name, self.model, self.num_timesteps, self.cpu_start, self.episode_seed)
            print(json.dumps(line), flush=True)
        return True


def merge_settings(base: dict, overrides: dict) -> dict:
    """``overrides`` over ``base``, with their ``policy_kwargs`` merged too."""
    policy_kwargs = {**base.get("policy_kwargs", {}), **overrides.get("policy_kwargs", {})}
    return {**base, **overrides, "policy_kwargs": policy_kwargs}


def build_model(
    overrides: dict, n_envs: int, seed: int, norm_obs: bool, preset: str = "fast", iddpg: bool = False
) -> MADDPG | IDDPG:
    """The model of one sweep run: the preset (``"fast"`` or ``"paper"``) with ``overrides`` over it
    (``policy_kwargs`` merged), on ``n_envs`` batched worlds, under ``VecNormalize`` with ``norm_obs``."""
    hyperparams = merge_settings(PAPER_HYPERPARAMS if preset == "paper" else FAST_HYPERPARAMS, overrides)
    vectorised = n_envs > 1 or norm_obs  # VecNormalize wraps a VecEnv
    env = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed) if vectorised else gym.make(ENV_ID)
    if norm_obs:
        env = VecNormalize(env, norm_reward=False)
    return (IDDPG if iddpg else MADDPG)("MlpPolicy", env, seed=seed, **hyperparams)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("name", help="a label for the printed lines (and the saved model's file name)")
    parser.add_argument("timesteps", type=int)
    parser.add_argument("overrides", type=json.loads, help="JSON keyword arguments over the preset")
    parser.add_argument("--preset", choices=["fast", "paper"], default="fast")
    parser.add_argument("--iddpg", action="store_true", help="train IDDPG instead of MADDPG")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=pathlib.Path, default=pathlib.Path("results/speaker_listener_sweep"))
    parser.add_argument("--n-envs", type=int, default=1, help="worlds (more than one: the batched envs)")
    parser.add_argument(
        "--episode-seed", type=int, default=10_000, help="reset seed of the first report episode (tuning: 100000)"
    )
    parser.add_argument("--norm-obs", action="store_true", help="VecNormalize(norm_obs=True, norm_reward=False)")
    args = parser.parse_args()
    th.set_num_threads(1)
    model = build_model(args.overrides, args.n_envs, args.seed, args.norm_obs, args.preset, args.iddpg)
    checkpoints = {args.timesteps * k // 4 for k in (1, 2, 3, 4)}
    reports = CheckpointReports(args.name, checkpoints, time.process_time(), args.episode_seed)
    model.learn(args.timesteps, callback=reports)
    args.out.mkdir(parents=True, exist_ok=True)
    model.save(args.out / f"{args.name}.zip")


if __name__ == "__main__":
    main()
