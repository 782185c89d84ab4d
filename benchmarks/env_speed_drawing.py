"""Environment stepping speed: the drawing env against mpe2's simple_spread, at 3 and 20 agents.

Run ``python benchmarks/env_speed_drawing.py [seconds_per_case]``. Every case steps random
actions (drawn beforehand, so the policy costs nothing) and resets when an episode ends (25
steps); a joint env-step is one step of every agent. Forms:

- ``parallel``: the PettingZoo ``ParallelEnv`` (dicts of actions and observations);
- ``joint``: the same env behind :class:`~sb3_maddpg.envs.JointEnv`, the form SB3 steps.

It prints steps/s, the ratio to mpe2 at the same agent count and form (target: at least 20x
at 20 agents), and the projected time of 10,000 episodes x 25 steps of env stepping alone.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

EPISODES, EPISODE_STEPS = 10_000, 25


def _drawing(n_agents: int, mode: str = "trace"):
    from sb3_maddpg.envs.drawing import image_drawing_v0

    return image_drawing_v0.parallel_env(n_agents=n_agents, mode=mode, max_cycles=EPISODE_STEPS)


def _mpe_spread(n_agents: int):
    from mpe2 import simple_spread_v3

    return simple_spread_v3.parallel_env(N=n_agents, max_cycles=EPISODE_STEPS, continuous_actions=True)


def _time_parallel(make: Callable[[], Any], seconds: float, seed: int = 0) -> float:
    env = make()
    env.reset(seed=seed)
    agents = list(env.possible_agents)
    rng = np.random.default_rng(seed)
    pool = [
        dict(zip(agents, acts, strict=True)) for acts in rng.uniform(0, 1, (256, len(agents), 5)).astype(np.float32)
    ]
    steps, start = 0, time.perf_counter()
    while True:
        for actions in pool:
            env.step(actions)
            steps += 1
            if not env.agents:
                env.reset()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            env.close()
            return steps / elapsed


def _time_joint(make: Callable[[], Any], seconds: float, seed: int = 0) -> float:
    from sb3_maddpg.envs import JointEnv

    env = JointEnv(make())
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    pool = rng.uniform(0, 1, (256, *env.action_space.shape)).astype(np.float32)
    steps, start = 0, time.perf_counter()
    while True:
        for action in pool:
            _, _, terminated, truncated, _ = env.step(action)
            steps += 1
            if terminated or truncated:
                env.reset()
        elapsed = time.perf_counter() - start
        if elapsed >= seconds:
            env.close()
            return steps / elapsed


def run(seconds_per_case: float = 2.0, agent_counts: tuple[int, ...] = (3, 20)) -> list[dict]:
    """Time every (env, agent count, form) case; return one dict per case.

    Each dict has ``env``, ``n_agents``, ``form``, ``steps_per_s``, and for the drawing env
    ``ratio_vs_mpe2`` (to simple_spread at the same agent count and form) and
    ``projected_10k_episodes_s`` (seconds for 10,000 x 25 steps).
    """
    cases = [
        ("image_tracing", lambda n: _drawing(n, "trace")),
        ("image_filling", lambda n: _drawing(n, "fill")),
        ("mpe2_simple_spread", _mpe_spread),
    ]
    results = []
    for n in agent_counts:
        for form, timer in (("parallel", _time_parallel), ("joint", _time_joint)):
            rates = {name: timer(partial(make, n), seconds_per_case) for name, make in cases}
            for name, rate in rates.items():
                row = {"env": name, "n_agents": n, "form": form, "steps_per_s": rate}
                if name != "mpe2_simple_spread":
                    row["ratio_vs_mpe2"] = rate / rates["mpe2_simple_spread"]
                    row["projected_10k_episodes_s"] = EPISODES * EPISODE_STEPS / rate
                results.append(row)
    return results


def format_results(results: list[dict]) -> str:
    lines = [f"{'env':<20} {'agents':>6} {'form':<9} {'steps/s':>10} {'x mpe2':>8} {'10k episodes':>13}"]
    for r in results:
        ratio = f"{r['ratio_vs_mpe2']:.1f}x" if "ratio_vs_mpe2" in r else ""
        projected = f"{r['projected_10k_episodes_s'] / 60:.1f} min" if "projected_10k_episodes_s" in r else ""
        lines.append(
            f"{r['env']:<20} {r['n_agents']:>6} {r['form']:<9} {r['steps_per_s']:>10.0f} {ratio:>8} {projected:>13}"
        )
    return "\n".join(lines)


def summary(results: list[dict], n_agents: int = 20) -> str:
    """One line per form at ``n_agents``: the tracing env's ratio to mpe2 and projected 10k-episode time."""
    lines = []
    for r in results:
        if r["env"] == "image_tracing" and r["n_agents"] == n_agents:
            verdict = "meets" if r["ratio_vs_mpe2"] >= 20 else "misses"
            lines.append(
                f"{n_agents} agents, {r['form']}: {r['ratio_vs_mpe2']:.1f}x mpe2 ({verdict} the 20x target); "
                f"{EPISODES:,} episodes x {EPISODE_STEPS} steps = {r['projected_10k_episodes_s'] / 60:.1f} min "
                "of env stepping"
            )
    return "\n".join(lines)


if __name__ == "__main__":
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 2.0
    table = run(seconds)
    print(format_results(table))
    print(summary(table))
