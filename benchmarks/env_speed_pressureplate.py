"""Joint env-steps per second of the PressurePlate environments under random actions.

A joint step is one ``step`` of all agents together. Each case is timed twice over: the PettingZoo
parallel env itself (dict actions), and its Gymnasium joint form from ``gymnasium.make`` (the
:class:`~sb3_maddpg.envs.joint_env.JointEnv` adapter, what SB3 steps). Episodes are reset as they
end, and the resets count in the time.

Run ``python benchmarks/env_speed_pressureplate.py [seconds_per_case]``.
"""

from __future__ import annotations

import importlib
import sys
import time

import gymnasium
import numpy as np

import sb3_maddpg.envs  # noqa: F401  (registers the ids)
from sb3_maddpg.envs.registration import ENV_TABLE, NAMESPACE

CASES = ("PressurePlate-linear-4p-v0", "PressurePlate-linear-6p-v0", "PressurePlateTimed-v0")
_N_ACTIONS = 4096  # pre-drawn random joint actions, cycled, so the sampling stays out of the timing


def _make_parallel(name: str):
    factory, defaults = ENV_TABLE[name]
    module, _, attr = factory.partition(":")
    return getattr(importlib.import_module(module), attr)(**defaults)


def _time_parallel(name: str, seconds: float) -> tuple[int, int, float, float]:
    env = _make_parallel(name)
    env.reset(seed=0)
    agents = env.possible_agents
    actions = np.random.default_rng(0).integers(0, 5, size=(_N_ACTIONS, len(agents))).tolist()
    steps = 0
    start, cpu_start = time.perf_counter(), time.process_time()
    while True:
        for joint in actions:
            env.step(dict(zip(agents, joint, strict=True)))
            if not env.agents:
                env.reset()
        steps += len(actions)
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return len(agents), steps, elapsed, time.process_time() - cpu_start


def _time_joint(name: str, seconds: float) -> tuple[int, int, float, float]:
    env = gymnasium.make(f"{NAMESPACE}/{name}")
    env.reset(seed=0)
    n_agents = env.observation_space.shape[0]
    actions = np.random.default_rng(0).integers(0, 5, size=(_N_ACTIONS, n_agents))
    steps = 0
    start, cpu_start = time.perf_counter(), time.process_time()
    while True:
        for joint in actions:
            _, _, terminated, truncated, _ = env.step(joint)
            if terminated or truncated:
                env.reset()
        steps += len(actions)
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            return n_agents, steps, elapsed, time.process_time() - cpu_start


def run(seconds_per_case: float = 2.0) -> list[dict]:
    """Time every case for about ``seconds_per_case`` seconds (at least 4,096 steps).

    :return: one dict per case: ``env``, ``api`` (``"parallel"`` or ``"joint"``), ``n_agents``,
        ``steps``, ``seconds``, ``steps_per_s`` (joint env-steps per wall-clock second) and
        ``cpu_steps_per_s`` (per second of this process's CPU time: steadier on a shared machine)
    """
    results = []
    for name in CASES:
        for api, timer in (("parallel", _time_parallel), ("joint", _time_joint)):
            n_agents, steps, elapsed, cpu = timer(name, seconds_per_case)
            results.append(
                {
                    "env": f"{NAMESPACE}/{name}",
                    "api": api,
                    "n_agents": n_agents,
                    "steps": steps,
                    "seconds": round(elapsed, 3),
                    "steps_per_s": round(steps / elapsed, 1),
                    "cpu_steps_per_s": round(steps / max(cpu, 1e-9), 1),
                }
            )
    return results


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    print(f"{'env':42s} {'api':9s} {'agents':>6s} {'steps/s':>10s} {'steps/cpu-s':>12s}")
    for row in run(seconds):
        print(
            f"{row['env']:42s} {row['api']:9s} {row['n_agents']:6d} "
            f"{row['steps_per_s']:10,.0f} {row['cpu_steps_per_s']:12,.0f}"
        )
