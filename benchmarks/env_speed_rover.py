"""Joint steps per second of the rover domain with random actions.

A joint step is one ``step`` of the whole team in one world. The random actions are drawn in
one batch before the clock starts, so the figure is the env's own cost. Cases: the PettingZoo
parallel env at the rover paper's defaults, the same through the Gymnasium joint form
(``gymnasium.make("sb3_maddpg/RoverDomain-v0")``), the reward variants that need counterfactual
teams (D, D++), and the batched form: ``n_envs`` worlds in the same numpy calls, bare
(``rover_domain_v0.batched_env``) and as SB3 steps it (``sb3_maddpg.make_vec_env``, with the
per-world info dicts and automatic resets). There a call steps ``n_envs`` joint steps. The
target is at least 10,000 joint steps/s at the defaults on 2 cores. mpe2's ``simple_spread`` (3 agents)
runs in the same call as a yardstick: on a shared machine both slow down together, so their
ratio is steadier than either figure.

Run: ``python benchmarks/env_speed_rover.py [seconds_per_case]``.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import gymnasium
import numpy as np

import sb3_maddpg.envs  # noqa: F401  (registers the ids)
from sb3_maddpg.envs.rover.rover_domain_v0 import parallel_env

CASES: list[tuple[str, str, dict[str, Any]]] = [
    ("parallel, defaults (global G)", "parallel", {}),
    ("reference: mpe2 simple_spread N=3", "mpe2", {}),
    ("joint gymnasium, defaults", "joint", {}),
    ("batched, 8 worlds", "batched", {"n_envs": 8}),
    ("batched, 32 worlds", "batched", {"n_envs": 32}),
    ("SB3 VecEnv, 8 worlds", "vec", {"n_envs": 8}),
    ("SB3 VecEnv, 32 worlds", "vec", {"n_envs": 32}),
    ("parallel, difference reward", "parallel", {"reward": "difference"}),
    ("parallel, D++", "parallel", {"reward": "dpp"}),
    ("parallel, closest sensor", "parallel", {"sensor_model": "closest"}),
]

_BATCH = 10_000


def _time_parallel(kwargs: dict[str, Any], seconds: float) -> tuple[int, float, float]:
    env = parallel_env(**kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (_BATCH, env.n_rovers, 2)).astype(np.float32)
    agents = env.possible_agents
    env.reset(seed=0)
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        for i in range(1000):
            joint = actions[(steps + i) % _BATCH]
            _, _, _, truncations, _ = env.step(dict(zip(agents, joint, strict=True)))
            if truncations[agents[0]]:
                env.reset()
        steps += 1000
    return steps, time.perf_counter() - start, time.process_time() - cpu_start


def _time_joint(kwargs: dict[str, Any], seconds: float) -> tuple[int, float, float]:
    env = gymnasium.make("sb3_maddpg/RoverDomain-v0", **kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (_BATCH, *env.action_space.shape)).astype(np.float32)
    env.reset(seed=0)
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        for i in range(1000):
            _, _, terminated, truncated, _ = env.step(actions[(steps + i) % _BATCH])
            if terminated or truncated:
                env.reset()
        steps += 1000
    return steps, time.perf_counter() - start, time.process_time() - cpu_start


def _time_batched(kwargs: dict[str, Any], seconds: float) -> tuple[int, float, float]:
    from sb3_maddpg.envs.rover.rover_domain_v0 import batched_env

    batch = batched_env(**kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (_BATCH // batch.n_envs, batch.n_envs, batch.n_rovers, 2))
    batch.reset(seeds=list(range(batch.n_envs)))
    calls, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        for i in range(100):
            _, _, _, truncations, _ = batch.step(actions[(calls + i) % len(actions)])
            if truncations[:, 0].any():
                batch.reset(worlds=truncations[:, 0])
        calls += 100
    return calls * batch.n_envs, time.perf_counter() - start, time.process_time() - cpu_start


def _time_vec(kwargs: dict[str, Any], seconds: float) -> tuple[int, float, float]:
    from sb3_maddpg.common.vec_env import make_vec_env

    vec_env = make_vec_env("sb3_maddpg/RoverDomain-v0", seed=0, **kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (_BATCH // vec_env.num_envs, vec_env.num_envs, *vec_env.action_space.shape))
    actions = actions.astype(np.float32)
    vec_env.reset()
    calls, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        for i in range(100):
            vec_env.step(actions[(calls + i) % len(actions)])
        calls += 100
    return calls * vec_env.num_envs, time.perf_counter() - start, time.process_time() - cpu_start


def _time_mpe2(kwargs: dict[str, Any], seconds: float) -> tuple[int, float, float]:
    """mpe2's simple_spread (3 agents, continuous actions): a yardstick that scales with the machine's load."""
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=3, max_cycles=25, continuous_actions=True, **kwargs)
    rng = np.random.default_rng(0)
    actions = rng.uniform(0.0, 1.0, (_BATCH, 3, 5)).astype(np.float32)
    agents = env.possible_agents
    env.reset(seed=0)
    steps, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        for i in range(500):
            env.step(dict(zip(agents, actions[(steps + i) % _BATCH], strict=True)))
            if not env.agents:
                env.reset()
        steps += 500
    return steps, time.perf_counter() - start, time.process_time() - cpu_start


_TIMERS = {
    "parallel": _time_parallel,
    "joint": _time_joint,
    "mpe2": _time_mpe2,
    "batched": _time_batched,
    "vec": _time_vec,
}


def run(seconds_per_case: float = 2.0) -> list[dict]:
    """Time every case; return one row per case.

    ``steps_per_s`` is per wall-clock second; ``steps_per_cpu_s`` per second of this process's CPU
    time, which other processes competing for the cores inflate less.

    :param seconds_per_case: wall-clock seconds spent stepping each case
    :return: rows ``{"case", "form", "kwargs", "steps", "seconds", "cpu_seconds", "steps_per_s", "steps_per_cpu_s"}``
    """
    rows = []
    for name, form, kwargs in CASES:
        steps, seconds, cpu_seconds = _TIMERS[form](kwargs, seconds_per_case)
        rows.append(
            {
                "case": name,
                "form": form,
                "kwargs": kwargs,
                "steps": steps,
                "seconds": seconds,
                "cpu_seconds": cpu_seconds,
                "steps_per_s": steps / seconds,
                "steps_per_cpu_s": steps / max(cpu_seconds, 1e-9),
            }
        )
    return rows


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    for row in run(seconds):
        print(
            f"{row['case']:<32} {row['steps_per_s']:>10,.0f} joint steps/s "
            f"({row['steps_per_cpu_s']:,.0f} per CPU second)"
        )
