"""Competing teams on batched worlds: ``reward_team`` keeps the batched form and scores as ``JointEnv`` does."""

import gymnasium as gym
import numpy as np
import pytest

import sb3_maddpg  # noqa: F401  (registers the ids)
from sb3_maddpg.common.vec_env import BatchedVecEnv, make_vec_env

COMPETITIVE = [
    ("sb3_maddpg/SimpleTag-v0", "adversary"),
    ("sb3_maddpg/SimpleAdversary-v0", "agent"),
    ("sb3_maddpg/SimplePush-v0", "agent"),
    ("sb3_maddpg/SimpleCrypto-v0", "bob"),
]


@pytest.mark.parametrize(("env_id", "team"), COMPETITIVE)
def test_batched_scalar_follows_the_reward_team_as_the_single_env(env_id, team):
    vec_env = make_vec_env(env_id, n_envs=2, seed=0, env_kwargs={"reward_team": team})
    assert isinstance(vec_env, BatchedVecEnv)
    single = gym.make(env_id, reward_team=team)
    vec_env.reset()
    single.reset(seed=0)
    for _ in range(25):
        actions = np.stack([vec_env.action_space.sample() for _ in range(2)])
        _, rewards, dones, infos = vec_env.step(actions)
        _, reward, _, _, info = single.step(actions[0])
        np.testing.assert_allclose(rewards[0], reward, atol=1e-5)
    assert dones.all()
    team_returns = {key: value for key, value in infos[0].items() if key.startswith("team_return/")}
    assert team_returns.keys() == {key for key in info if key.startswith("team_return/")}
    for key, value in team_returns.items():
        assert value == pytest.approx(info[key], abs=1e-4)
    assert infos[0]["episode"]["r"] == pytest.approx(infos[0][f"team_return/{team}"], abs=1e-4)


def test_batched_reward_team_is_not_the_mean_over_every_agent():
    mixed = make_vec_env("sb3_maddpg/SimpleAdversary-v0", n_envs=2, seed=0)
    good = make_vec_env("sb3_maddpg/SimpleAdversary-v0", n_envs=2, seed=0, env_kwargs={"reward_team": "agent"})
    mixed.reset(), good.reset()
    differs = False
    for _ in range(25):
        actions = np.stack([mixed.action_space.sample() for _ in range(2)])
        _, mixed_rewards, _, infos = mixed.step(actions)
        _, good_rewards, _, _ = good.step(actions)
        agent_rewards = infos[0]["agent_rewards"]
        np.testing.assert_allclose(mixed_rewards[0], agent_rewards.mean(), atol=1e-6)
        differs |= not np.allclose(mixed_rewards, good_rewards)
    assert differs, "the good agents' reward never differed from the mean over every agent"


def test_an_unknown_reward_team_is_refused_naming_the_teams():
    with pytest.raises(ValueError, match=r"reward_team='wolves'.*'adversary', 'agent'"):
        make_vec_env("sb3_maddpg/SimpleTag-v0", n_envs=2, env_kwargs={"reward_team": "wolves"})
