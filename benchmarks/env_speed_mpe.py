"""Env steps per second of the batched MPE (simple_spread) beside raw mpe2, in alternating rounds.

An env step is one step of the whole team in one world: a batch step of ``E`` worlds counts
``E`` env steps. Raw mpe2 is the bare ``mpe2.simple_spread_v3.parallel_env`` (continuous
actions, no wrappers) stepped with random actions; the batched form is
:class:`~sb3_maddpg.envs.mpe.batched.SimpleSpreadBatch` (bare: the worlds reset together when
their 25-step episodes end) and, at 64 worlds, the ``BatchedVecEnv`` SB3 trains on
(``sb3_maddpg.make_vec_env``: per-world infos, automatic resets, Monitor records). Random
actions are drawn before the clock starts. Every case runs once per round, in turn; figures
are medians over the rounds and ratios medians of the per-round ratios to raw mpe2 at the same N.
Targets (2-core CPU): ``E = 64`` at least 100x raw mpe2 at ``N = 3`` and 200x at ``N = 20``.

Run: ``python benchmarks/env_speed_mpe.py [seconds_per_case] [rounds]``.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import numpy as np

import sb3_maddpg.envs  # noqa: F401  (registers the ids)

N_AGENTS = (3, 20)
N_ENVS = (1, 64, 1024)
_ACTIONS = 64  # pre-drawn action sets, cycled


def _mpe2_rate(n: int, seconds: float) -> float:
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=n, max_cycles=25, continuous_actions=True)
    env.reset(seed=0)
    agents = env.possible_agents
    rng = np.random.default_rng(0)
    actions = [dict(zip(agents, rng.uniform(0, 1, (n, 5)).astype(np.float32), strict=True)) for _ in range(_ACTIONS)]
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for i in range(25):
            env.step(actions[(steps + i) % _ACTIONS])
        env.reset()
        steps += 25
    return steps / (time.perf_counter() - start)


def _batch_rate(n: int, n_envs: int, seconds: float, vec_env: bool = False) -> float:
    from sb3_maddpg.common.vec_env import make_vec_env
    from sb3_maddpg.envs.mpe.batched import SimpleSpreadBatch

    rng = np.random.default_rng(0)
    actions = rng.uniform(0, 1, (_ACTIONS, n_envs, n, 5)).astype(np.float32)
    if vec_env:
        venv = make_vec_env("sb3_maddpg/SimpleSpread-v0", n_envs=n_envs, seed=0, env_kwargs={"N": n})
        venv.reset()
        step: Any = venv.step
        reset = None
    else:
        batch = SimpleSpreadBatch(n_envs=n_envs, N=n)
        batch.reset(seeds=list(range(n_envs)))
        step, reset = batch.step, batch.reset
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for i in range(25):
            step(actions[(steps + i) % _ACTIONS])
        if reset is not None:
            reset()
        steps += 25
    return steps * n_envs / (time.perf_counter() - start)


def cases() -> list[tuple[str, int, Any]]:
    rows: list[tuple[str, int, Any]] = []
    for n in N_AGENTS:
        rows.append((f"raw mpe2 N={n}", n, lambda s, n=n: _mpe2_rate(n, s)))
        for e in N_ENVS:
            rows.append((f"batched N={n} E={e}", n, lambda s, n=n, e=e: _batch_rate(n, e, s)))
        rows.append((f"BatchedVecEnv N={n} E=64", n, lambda s, n=n: _batch_rate(n, 64, s, vec_env=True)))
    return rows


def run(seconds: float = 2.0, rounds: int = 3) -> list[dict[str, Any]]:
    """One row per case: median env steps/s, and the median and range of its ratios to raw mpe2 at its N."""
    table = cases()
    per_case = seconds / rounds
    rates: dict[str, list[float]] = {name: [] for name, _, _ in table}
    for _ in range(rounds):
        for name, _, measure in table:
            rates[name].append(measure(per_case))
    rows = []
    for name, n, _ in table:
        raw = np.array(rates[f"raw mpe2 N={n}"])
        ratios = np.array(rates[name]) / raw
        rows.append(
            {
                "case": name,
                "env_steps_per_s": float(np.median(rates[name])),
                "x_mpe2": float(np.median(ratios)),
                "x_range": f"{ratios.min():.1f}-{ratios.max():.1f}",
            }
        )
    return rows


def main() -> None:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    rounds = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    print(f"medians of {rounds} alternating rounds, {seconds / rounds:.2f} s per case per round")
    for row in run(seconds, rounds):
        rate, ratio = row["env_steps_per_s"], row["x_mpe2"]
        print(f"  {row['case']:<26} {rate:>12,.0f} env steps/s  {ratio:>8.1f}x mpe2  ({row['x_range']})")


if __name__ == "__main__":
    main()
