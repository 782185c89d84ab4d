"""The parameter-sharing PPO baseline through SuperSuit, with SB3 2.9's seeding and truncation traps handled."""

import gymnasium as gym
import numpy as np
import pettingzoo
import pytest
from conftest import SPEAKER_LISTENER, SPREAD
from stable_baselines3 import PPO

from sb3_maddpg.baselines import SharedPolicyAdapter, make_supersuit_vec_env
from sb3_maddpg.common.evaluation import evaluate_agents


def test_one_sub_env_per_agent_with_padding_and_ids():
    venv = make_supersuit_vec_env(SPEAKER_LISTENER, n_envs=3, seed=0, env_kwargs=dict(continuous_actions=False))
    assert venv.num_envs == 3 * 2
    assert venv.observation_space.shape == (11 + 2,) and venv.action_space.n == 5
    obs = venv.reset()
    assert obs.shape == (6, 13)
    speaker, listener = obs[0], obs[1]
    assert np.all(speaker[3:11] == 0)  # the speaker's 3 values, zero-padded to the listener's 11
    assert speaker[11:].tolist() == [1.0, 0.0] and listener[11:].tolist() == [0.0, 1.0]
    without_ids = make_supersuit_vec_env(SPREAD, n_envs=1, seed=0, agent_ids=False)
    assert without_ids.observation_space.shape == (18,)


def test_a_parallel_env_is_accepted_and_a_joint_env_refused():
    parallel = pettingzoo.make("parallel", SPREAD)
    assert make_supersuit_vec_env(parallel, n_envs=2).num_envs == 6
    with pytest.raises(TypeError, match="cannot be split back into agents"):
        make_supersuit_vec_env(gym.make(SPREAD))


def test_seeding_through_sb3_does_not_crash_and_reproduces():
    def first_obs() -> np.ndarray:
        model = PPO("MlpPolicy", make_supersuit_vec_env(SPREAD, n_envs=2), n_steps=16, batch_size=32, seed=7)
        return model.env.reset()  # SB3 called env.seed(7): this reset uses it

    first = first_obs()
    assert np.array_equal(first, first_obs())
    copies = first.reshape(2, 3, -1)
    assert not np.array_equal(copies[0], copies[1])  # copy k is seeded with seed + k


def test_time_limit_is_a_truncation_not_a_termination():
    venv = make_supersuit_vec_env(SPREAD, n_envs=1, seed=0)  # 25-step episodes, never terminated
    venv.reset()
    for step in range(25):
        _, _, dones, infos = venv.step(np.stack([venv.action_space.sample() for _ in range(3)]))
        assert dones.all() == (step == 24)
    for info in infos:
        assert info["TimeLimit.truncated"] and "terminal_observation" in info
        assert info["episode"]["l"] == 25  # VecMonitor's per-agent episode statistics


def test_adapter_acts_on_the_joint_env(continuous):
    env = gym.make(SPEAKER_LISTENER, continuous_actions=continuous)
    venv = make_supersuit_vec_env(SPEAKER_LISTENER, n_envs=1, seed=0, env_kwargs=dict(continuous_actions=continuous))
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=32, seed=0)
    adapter = SharedPolicyAdapter.for_env(model, env)
    obs, _ = env.reset(seed=0)
    action, _ = adapter.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape and env.action_space.contains(action.astype(env.action_space.dtype))
    # The adapter feeds the policy exactly what the SuperSuit env would have fed it.
    rows = np.concatenate([obs, np.eye(2, dtype=np.float32)], axis=1)
    expected = model.predict(rows, deterministic=True)[0]
    if not continuous:
        expected = np.where(expected < [3, 5], expected, 0)
    assert np.array_equal(action, expected)
    assert adapter.predict(np.stack([obs, obs]), deterministic=True)[0].shape == (2, *env.action_space.shape)
    result = evaluate_agents(adapter, env, n_episodes=2)
    assert "target_distance" in result.final_metrics


def test_ppo_baseline_learns_cooperative_communication():
    """Seeded smoke run (about 30 s): shared-policy PPO ends closer to the target than untrained."""
    env = gym.make(SPEAKER_LISTENER)
    venv = make_supersuit_vec_env(SPEAKER_LISTENER, n_envs=4, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=50, batch_size=200, learning_rate=1e-3, seed=0)
    adapter = SharedPolicyAdapter.for_env(model, env)
    untrained = evaluate_agents(adapter, env, n_episodes=20, seed=1000).mean("target_distance_mean")
    model.learn(30_000)
    trained = evaluate_agents(adapter, env, n_episodes=20, seed=1000).mean("target_distance_mean")
    assert trained < 0.85 * untrained, (trained, untrained)
