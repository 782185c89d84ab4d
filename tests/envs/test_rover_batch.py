"""The batched rover domain: every world steps exactly as its own RoverDomainEnv would."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_maddpg.envs.rover import rewards
from sb3_maddpg.envs.rover.rover_domain_v0 import batched_env, parallel_env

VARIANTS = [
    {},
    {"reward": "difference"},
    {"reward": "dpp", "coupling": 3},
    {"reward": "local", "reward_timing": "final"},
    {"reward": "global", "reward_timing": "final"},
    {"sensor_model": "closest"},
    {"sensor_model": "density", "capture": "binary"},
    {"n_rovers": 3, "n_pois": 5, "n_sectors": 8, "max_cycles": 7, "rover_spawn": "uniform"},
]


@pytest.mark.parametrize("kwargs", VARIANTS, ids=lambda kw: ",".join(f"{k}={v}" for k, v in kw.items()) or "defaults")
def test_every_world_matches_its_own_env(kwargs):
    n_envs, seeds = 3, [7, 8, 9]
    batch = batched_env(n_envs, **kwargs)
    singles = [parallel_env(**kwargs) for _ in range(n_envs)]
    agents = singles[0].possible_agents
    observations = batch.reset(seeds=seeds)
    for i, env in enumerate(singles):
        expected, _ = env.reset(seed=seeds[i])
        np.testing.assert_array_equal(observations[i], np.stack([expected[a] for a in agents]))
    rng = np.random.default_rng(0)
    max_cycles = singles[0].max_cycles
    for _ in range(2 * max_cycles + 5):  # across two resets
        actions = rng.uniform(-1.2, 1.2, (n_envs, len(agents), 2))
        observations, step_rewards, terminations, truncations, metrics = batch.step(actions)
        states = batch.state()
        for i, env in enumerate(singles):
            obs, rew, term, trunc, infos = env.step(dict(zip(agents, actions[i], strict=True)))
            np.testing.assert_array_equal(observations[i], np.stack([obs[a] for a in agents]))
            np.testing.assert_array_equal(step_rewards[i], [rew[a] for a in agents])
            np.testing.assert_array_equal(terminations[i], [term[a] for a in agents])
            np.testing.assert_array_equal(truncations[i], [trunc[a] for a in agents])
            assert {k: v[i] for k, v in metrics.items()} == infos[agents[0]]["metrics"]
            np.testing.assert_array_equal(states[i], env.state())
        ended = truncations[:, 0]
        if ended.any():
            batch.reset(worlds=ended)
            for i in np.flatnonzero(ended):
                singles[i].reset()


def test_batched_step_rewards_sum_to_the_trajectory_reward():
    batch = batched_env(4, reward="difference")
    batch.reset(seeds=[0, 1, 2, 3])
    rng = np.random.default_rng(1)
    # Rovers walk towards the first POI of their world, so some POIs get observed.
    totals, trajectory = np.zeros((4, 4)), []
    for _ in range(50):
        towards = batch._poi_positions[:, :1] - batch._rover_positions
        actions = np.clip(towards, -1, 1) + rng.normal(0, 0.3, towards.shape)
        _, step_rewards, _, _, _ = batch.step(actions)
        trajectory.append(batch._rover_positions.copy())
        totals += step_rewards
    trajectory = np.stack(trajectory, axis=1)
    for i in range(4):
        expected = rewards.trajectory_rewards(trajectory[i], batch._poi_positions[i], np.ones(10), "difference")
        np.testing.assert_allclose(totals[i], expected, atol=1e-9)
    assert totals.any(), "no POI was observed: the check above proved nothing"


def test_render_of_one_world():
    batch = batched_env(2, render_mode="rgb_array", render_size=64)
    batch.reset(seeds=[0, 1])
    batch.step(np.zeros((2, 4, 2)))
    first, second = batch.render(0), batch.render(1)
    assert first.shape == (64, 64, 3) and not np.array_equal(first, second)


def test_bad_input_is_explained():
    with pytest.raises(ValueError, match="n_envs must be a positive integer"):
        batched_env(0)
    batch = batched_env(2)
    batch.reset()
    with pytest.raises(ValueError, match=r"shape \(2, 4, 2\)"):
        batch.step(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN or inf"):
        batch.step(np.full((2, 4, 2), np.nan))
