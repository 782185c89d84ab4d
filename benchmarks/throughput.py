"""Training throughput: env steps per second while learning, beside raw env stepping.

On ``SimpleSpread-v0`` (N=3, 25-step episodes), in one run:

- raw: random joint actions through the same ``Monitor`` + ``DummyVecEnv`` that SB3 trains on;
- paper preset: one update every 100 env steps, batch 1024 (the authors' loop);
- dense preset: one update every env step, batch 256 (SB3's TD3-style default).

Learning is timed after the warm-up (``learning_starts``), so the figures are steady-state. Raw
stepping and the two presets take turns in each of ``--rounds`` rounds, and every figure is the
median of the rounds (a ratio: of the per-round ratios), so a change in the machine's speed during
the run cancels out of the ratio to raw stepping, the figure the issue's target speaks of (paper
preset >= 0.5).
``--env`` and ``--env-kwargs`` measure another env; the projected time of ``--project-episodes``
25-step episodes in each preset is printed (10,000 episodes at 20 drawing agents is the
collaborative-drawing target: under an hour).

    python benchmarks/throughput.py [--steps 5000] [--rounds 5] [--threads 1]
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
DENSE_STEP_DIVISOR = 5  # the dense preset is about ten times slower: it runs a fifth of the steps per round
UPDATES_PER_ROUND = 50  # the update alone: model.train(50, batch_size) after each round's learning


class RawStepping:
    """Random joint actions through the ``Monitor`` + ``DummyVecEnv`` that SB3 trains on."""

    def __init__(self, env_id: str, env_kwargs: dict) -> None:
        self.venv = make_vec_env(env_id, n_envs=1, seed=0, env_kwargs=env_kwargs)
        self.venv.reset()
        self.venv.action_space.seed(0)

    def steps_per_second(self, steps: int) -> float:
        actions = [np.array([self.venv.action_space.sample()]) for _ in range(steps)]
        start = time.perf_counter()
        for action in actions:
            self.venv.step(action)
        return steps / (time.perf_counter() - start)


class Training:
    """A model learning in one preset; ``learn`` continues where the last round stopped."""

    def __init__(self, env_id: str, env_kwargs: dict, preset: dict) -> None:
        self.preset = preset
        self.model = MADDPG(
            "MlpPolicy", make_vec_env(env_id, n_envs=1, seed=0, env_kwargs=env_kwargs), seed=0, **preset
        )
        self.model.learn(preset["learning_starts"])  # the warm-up: learning is timed after it

    def steps_per_second(self, steps: int) -> float:
        start = time.perf_counter()
        self.model.learn(steps, reset_num_timesteps=False)
        return steps / (time.perf_counter() - start)

    def seconds_per_update(self, n_updates: int) -> float:
        start = time.perf_counter()
        self.model.train(n_updates, self.preset["batch_size"])
        return (time.perf_counter() - start) / n_updates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000, help="timed env steps of the paper preset (and raw)")
    parser.add_argument("--rounds", type=int, default=5, help="alternating timing rounds (medians are printed)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--env", default="sb3_maddpg/SimpleSpread-v0")
    parser.add_argument("--env-kwargs", type=json.loads, default={}, help="JSON, e.g. '{\"n_agents\": 20}'")
    parser.add_argument("--project-episodes", type=int, default=10_000)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    raw = RawStepping(args.env, args.env_kwargs)
    trainings = {name: Training(args.env, args.env_kwargs, preset) for name, preset in PRESETS.items()}
    round_steps = max(args.steps // args.rounds, 1)
    rates: dict[str, list[float]] = {name: [] for name in ("raw", *PRESETS)}
    updates: dict[str, list[float]] = {name: [] for name in PRESETS}
    for _ in range(args.rounds):
        rates["raw"].append(raw.steps_per_second(round_steps))
        for name, training in trainings.items():
            steps = max(round_steps // DENSE_STEP_DIVISOR, 1) if name == "dense" else round_steps
            rates[name].append(training.steps_per_second(steps))
            updates[name].append(training.seconds_per_update(UPDATES_PER_ROUND))
    print(f"{args.env} {args.env_kwargs}, torch {th.__version__}, {args.threads} thread(s), {args.steps} timed steps")
    print(f"medians of {args.rounds} rounds, in each raw stepping and every preset in turn")
    projected = f"{args.project_episodes} episodes"
    header = (
        f"{'mode':<8} {'steps/s':>9} {'ratio to raw':>13} {'(range)':>11} {'ms per step':>12} {'ms per update':>14}"
    )
    print(f"{header} {projected:>16}")
    raw_rates = np.array(rates["raw"])
    for name, values in rates.items():
        rate, ratios = float(np.median(values)), np.array(values) / raw_rates
        minutes = args.project_episodes * 25 / rate / 60
        update_ms = f"{np.median(updates[name]) * 1e3:.2f}" if name in updates else "-"
        spread = f"{ratios.min():.2f}-{ratios.max():.2f}"
        print(
            f"{name:<8} {rate:>9.0f} {np.median(ratios):>13.2f} {spread:>11} {1e3 / rate:>12.3f} {update_ms:>14} "
            f"{minutes:>12.1f} min"
        )


if __name__ == "__main__":
    main()
