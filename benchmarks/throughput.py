"""Training throughput: env steps per second while learning, beside raw env stepping.

On ``SimpleSpread-v0`` (N=3, 25-step episodes, 3 agents, 2x64 networks, a 1e6 buffer), in one run:

- mpe2: the bare ``mpe2.simple_spread_v3.parallel_env`` stepped with random actions (no wrappers);
- raw: random joint actions through the same ``Monitor`` + ``DummyVecEnv`` that SB3 trains on;
- paper preset: one update every 100 env steps, batch 1024 (the authors' loop), on one env;
- paper xE: the same on ``E`` batched envs (``sb3_maddpg.make_vec_env``), one update every 96 env
  steps: ``train_freq=6, gradient_steps=1`` at 16 envs, ``train_freq=3, gradient_steps=2`` at 64
  (``train_freq`` counts vector steps, as in SB3);
- dense preset: one update every env step, batch 256 (SB3's TD3-style default), on one env, and
  on 16 batched envs (``train_freq=1, gradient_steps=16``).

An env step is one step of the team in one world (a vector step of ``E`` envs counts ``E``).
Learning is timed after the warm-up (``learning_starts``), so the figures are steady-state. Every
contender takes its turn in each of ``--rounds`` rounds, and every figure is the median of the
rounds (a ratio: of the per-round ratios), so a change in the machine's speed during the run
cancels out of the ratios. Targets (2-core CPU, one torch thread): the paper preset on 16
batched envs at least 3,500 env steps/s and 1.6x mpe2; the paper preset on one env >= 0.5 of raw.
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
from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

import sb3_maddpg  # noqa: F401
from sb3_maddpg import MADDPG
from sb3_maddpg.common.vec_env import BatchedVecEnv, make_vec_env

PAPER = dict(batch_size=1024, learning_starts=1024, learning_rate=1e-2, policy_kwargs=dict(net_arch=[64, 64]))
DENSE = dict(batch_size=256, learning_starts=1024, policy_kwargs=dict(net_arch=[64, 64]))
#: name -> (n_envs, batched, preset)
PRESETS = {
    "paper": (1, False, dict(PAPER, train_freq=100, gradient_steps=1)),
    "paper x16": (16, True, dict(PAPER, train_freq=6, gradient_steps=1)),
    "paper x64": (64, True, dict(PAPER, train_freq=3, gradient_steps=2)),
    "dense": (1, False, dict(DENSE, train_freq=1, gradient_steps=1)),
    "dense x16": (16, True, dict(DENSE, train_freq=1, gradient_steps=16)),
}
DENSE_STEP_DIVISOR = 5  # the dense preset is about ten times slower: it runs a fifth of the steps per round
UPDATES_PER_ROUND = 50  # the update alone: model.train(50, batch_size) after each round's learning


class Mpe2Stepping:
    """The bare mpe2 ``parallel_env`` of the scenario, random actions drawn before the clock starts."""

    def __init__(self, env_id: str, env_kwargs: dict) -> None:
        from mpe2 import simple_spread_v3

        if env_id != "sb3_maddpg/SimpleSpread-v0":
            raise ValueError("The mpe2 reference is simple_spread: run --env sb3_maddpg/SimpleSpread-v0.")
        self.env = simple_spread_v3.parallel_env(continuous_actions=True, **env_kwargs)
        self.env.reset(seed=0)
        rng, agents = np.random.default_rng(0), self.env.possible_agents
        self.actions = [
            dict(zip(agents, rng.uniform(0, 1, (len(agents), 5)).astype(np.float32), strict=True)) for _ in range(64)
        ]

    def steps_per_second(self, steps: int) -> float:
        start = time.perf_counter()
        for i in range(steps):
            self.env.step(self.actions[i % 64])
            if not self.env.agents:
                self.env.reset()
        return steps / (time.perf_counter() - start)


class RawStepping:
    """Random joint actions through the ``Monitor`` + ``DummyVecEnv`` that SB3 trains on."""

    def __init__(self, env_id: str, env_kwargs: dict) -> None:
        self.venv = sb3_make_vec_env(env_id, n_envs=1, seed=0, env_kwargs=env_kwargs)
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

    def __init__(self, env_id: str, env_kwargs: dict, n_envs: int, batched: bool, preset: dict) -> None:
        self.preset, self.n_envs = preset, n_envs
        if batched:
            venv = make_vec_env(env_id, n_envs=n_envs, seed=0, env_kwargs=env_kwargs)
            if not isinstance(venv, BatchedVecEnv):
                raise ValueError(f"{env_id} has no batched form.")
        else:
            venv = sb3_make_vec_env(env_id, n_envs=n_envs, seed=0, env_kwargs=env_kwargs)
        self.model = MADDPG("MlpPolicy", venv, seed=0, **preset)
        self.model.learn(preset["learning_starts"])  # the warm-up: learning is timed after it

    def steps_per_second(self, steps: int) -> float:
        block = self.n_envs * self.preset["train_freq"]
        steps = max(-(-steps // block) * block, block)  # whole update periods
        start_steps, start = self.model.num_timesteps, time.perf_counter()
        self.model.learn(steps, reset_num_timesteps=False)
        return (self.model.num_timesteps - start_steps) / (time.perf_counter() - start)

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
    parser.add_argument("--presets", nargs="*", default=list(PRESETS), choices=list(PRESETS))
    parser.add_argument("--project-episodes", type=int, default=10_000)
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    steppers = {"raw": RawStepping(args.env, args.env_kwargs)}
    if args.env == "sb3_maddpg/SimpleSpread-v0":
        steppers = {"mpe2": Mpe2Stepping(args.env, args.env_kwargs), **steppers}
    trainings = {name: Training(args.env, args.env_kwargs, *PRESETS[name]) for name in args.presets}
    round_steps = max(args.steps // args.rounds, 1)
    rates: dict[str, list[float]] = {name: [] for name in (*steppers, *trainings)}
    updates: dict[str, list[float]] = {name: [] for name in trainings}
    for _ in range(args.rounds):
        for name, stepper in steppers.items():
            rates[name].append(stepper.steps_per_second(round_steps))
        for name, training in trainings.items():
            steps = max(round_steps // DENSE_STEP_DIVISOR, 1) if name.startswith("dense") else round_steps
            rates[name].append(training.steps_per_second(steps))
            updates[name].append(training.seconds_per_update(UPDATES_PER_ROUND))
    print(f"{args.env} {args.env_kwargs}, torch {th.__version__}, {args.threads} thread(s), {args.steps} timed steps")
    print(f"medians of {args.rounds} rounds, in each every contender in turn; ranges are over the rounds")
    projected = f"{args.project_episodes} episodes"
    refs = list(steppers)
    header = f"{'mode':<10} {'steps/s':>9} {'(range)':>13}" + "".join(
        f" {'x ' + ref:>8} {'(range)':>11}" for ref in refs
    )
    print(f"{header} {'ms per update':>14} {projected:>16}")
    for name, values in rates.items():
        rate = float(np.median(values))
        row = f"{name:<10} {rate:>9.0f} {f'{min(values):.0f}-{max(values):.0f}':>13}"
        for ref in refs:
            ratios = np.array(values) / np.array(rates[ref])
            row += f" {np.median(ratios):>8.2f} {f'{ratios.min():.2f}-{ratios.max():.2f}':>11}"
        update_ms = f"{np.median(updates[name]) * 1e3:.2f}" if name in updates else "-"
        minutes = args.project_episodes * 25 / rate / 60
        print(f"{row} {update_ms:>14} {minutes:>12.1f} min")


if __name__ == "__main__":
    main()
