"""Training throughput: env steps per second while learning, beside raw env stepping.

On ``SimpleSpread-v0`` (N=3, 25-step episodes), in one run:

- raw: random joint actions through the same ``Monitor`` + ``DummyVecEnv`` that SB3 trains on;
- paper preset: one update every 100 env steps, batch 1024 (the authors' loop);
- dense preset: one update every env step, batch 256 (SB3's TD3-style default).

Learning is timed after the warm-up (``learning_starts``), so the figures are steady-state.
The ratio to raw stepping is what the issue's target speaks of (paper preset >= 0.5).
``--env`` and ``--env-kwargs`` measure another env; the projected time of ``--project-episodes``
25-step episodes in each preset is printed (10,000 episodes at 20 drawing agents is the
collaborative-drawing target: under an hour).

    python benchmarks/throughput.py [--steps 5000] [--threads 1]
    python benchmarks/throughput.py --env sb3_maddpg/ImageTracing-v0 --env-kwargs '{"n_agents": 20}'
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

import sb3_maddpg  # noqa: F401
from sb3_maddpg import MADDPG

PRESETS = {
    "paper": dict(train_freq=100, gradient_steps=1, batch_size=1024, learning_starts=1024, learning_rate=1e-2),
    "dense": dict(train_freq=1, gradient_steps=1, batch_size=256, learning_starts=1024),
}


def raw_steps_per_second(env_id: str, env_kwargs: dict, steps: int) -> float:
    venv = make_vec_env(env_id, n_envs=1, seed=0, env_kwargs=env_kwargs)
    venv.reset()
    venv.action_space.seed(0)
    actions = [np.array([venv.action_space.sample()]) for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        venv.step(action)
    return steps / (time.perf_counter() - start)


def training_steps_per_second(env_id: str, env_kwargs: dict, preset: dict, steps: int) -> tuple[float, float]:
    """Steady-state training env steps/s, and the time of one update alone (seconds)."""
    venv = make_vec_env(env_id, n_envs=1, seed=0, env_kwargs=env_kwargs)
    model = MADDPG("MlpPolicy", venv, seed=0, **preset)
    model.learn(preset["learning_starts"])
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    rate = steps / (time.perf_counter() - start)
    n_updates = 200
    start = time.perf_counter()
    model.train(n_updates, preset["batch_size"])
    return rate, (time.perf_counter() - start) / n_updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--env", default="sb3_maddpg/SimpleSpread-v0")
    parser.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON, e.g. '{\"n_agents\": 20}'")
    parser.add_argument("--project-episodes", type=int, default=10_000)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    raw = raw_steps_per_second(args.env, args.env_kwargs, args.steps)
    print(f"{args.env} {args.env_kwargs}, torch {th.__version__}, {args.threads} thread(s), {args.steps} timed steps")
    projected = f"{args.project_episodes} episodes"
    print(f"{'mode':<8} {'steps/s':>9} {'ratio to raw':>13} {'ms per step':>12} {'ms per update':>14} {projected:>16}")
    for name, preset in {"raw": None, **PRESETS}.items():
        rate, update = (
            (raw, None) if preset is None else training_steps_per_second(args.env, args.env_kwargs, preset, args.steps)
        )
        minutes = args.project_episodes * 25 / rate / 60
        update_ms = "-" if update is None else f"{update * 1e3:.2f}"
        print(f"{name:<8} {rate:>9.0f} {rate / raw:>13.2f} {1e3 / rate:>12.3f} {update_ms:>14} {minutes:>12.1f} min")


if __name__ == "__main__":
    main()
