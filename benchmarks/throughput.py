"""Training throughput: env steps per second while learning, beside raw env stepping.

On ``SimpleSpread-v0`` (N=3, 25-step episodes), in one run:

- raw: random joint actions through the same ``Monitor`` + ``DummyVecEnv`` that SB3 trains on;
- paper preset: one update every 100 env steps, batch 1024 (the authors' loop);
- dense preset: one update every env step, batch 256 (SB3's TD3-style default).

Learning is timed after the warm-up (``learning_starts``), so the figures are steady-state.
The ratio to raw stepping is what the issue's target speaks of (paper preset >= 0.5).

    python benchmarks/throughput.py [--steps 5000] [--threads 1]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

import sb3_maddpg  # noqa: F401
from sb3_maddpg import MADDPG

ENV_ID = "sb3_maddpg/SimpleSpread-v0"
PRESETS = {
    "paper": dict(train_freq=100, gradient_steps=1, batch_size=1024, learning_starts=1024, learning_rate=1e-2),
    "dense": dict(train_freq=1, gradient_steps=1, batch_size=256, learning_starts=1024),
}


def raw_steps_per_second(steps: int) -> float:
    venv = make_vec_env(ENV_ID, n_envs=1, seed=0)
    venv.reset()
    venv.action_space.seed(0)
    actions = [np.array([venv.action_space.sample()]) for _ in range(steps)]
    start = time.perf_counter()
    for action in actions:
        venv.step(action)
    return steps / (time.perf_counter() - start)


def training_steps_per_second(preset: dict, steps: int) -> tuple[float, float]:
    """Steady-state training env steps/s, and the time of one update alone (seconds)."""
    model = MADDPG("MlpPolicy", make_vec_env(ENV_ID, n_envs=1, seed=0), seed=0, **preset)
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
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    raw = raw_steps_per_second(args.steps)
    print(f"{ENV_ID} (N=3), torch {th.__version__}, {args.threads} thread(s), {args.steps} timed steps")
    print(f"{'mode':<8} {'steps/s':>9} {'ratio to raw':>13} {'ms per step':>12} {'ms per update':>14}")
    print(f"{'raw':<8} {raw:>9.0f} {1.0:>13.2f} {1e3 / raw:>12.3f} {'-':>14}")
    for name, preset in PRESETS.items():
        rate, update = training_steps_per_second(preset, args.steps)
        print(f"{name:<8} {rate:>9.0f} {rate / raw:>13.2f} {1e3 / rate:>12.3f} {update * 1e3:>14.2f}")


if __name__ == "__main__":
    main()
