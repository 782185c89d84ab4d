"""The reviewed risks of issue 18, each fixed and shown by a test that fails without the fix."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SPREAD
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
from torch import nn

from sb3_maddpg import MADDPG
from sb3_maddpg.common.buffers import MultiAgentReplayBuffer
from sb3_maddpg.common.evaluation import evaluate_agents
from sb3_maddpg.envs import JointEnv

SMALL = dict(buffer_size=200, learning_starts=10, batch_size=8, seed=0)


class ZeroSumDuel(ParallelEnv):
    """Two agents, one gains what the other loses: the team reward (their mean) is always 0."""

    metadata = {"name": "zero_sum_duel", "render_modes": []}
    possible_agents = ["a_0", "a_1"]

    def observation_space(self, agent):
        return spaces.Box(-1, 1, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Box(-1, 1, (1,), np.float32)

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return {a: np.zeros(2, np.float32) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.t += 1
        gain = float(actions["a_0"][0] - actions["a_1"][0])
        rewards = {"a_0": gain, "a_1": -gain}
        done = self.t >= 5
        obs = {a: np.full(2, self.t / 5, np.float32) for a in self.agents}
        return obs, rewards, dict.fromkeys(self.agents, False), dict.fromkeys(self.agents, done), {}


def test_reward_normalisation_is_refused_in_a_zero_sum_task():
    venv = VecNormalize(DummyVecEnv([lambda: JointEnv(ZeroSumDuel())]), norm_obs=False, norm_reward=True)
    model = MADDPG("MlpPolicy", venv, **SMALL)
    with pytest.raises(ValueError, match=r"norm_reward=True.*zero-sum.*norm_reward=False"):
        model.learn(40)
    # The risk was real: the team's return std is ~0, so VecNormalize's scale blows each agent's reward up.
    agent_rewards = model.replay_buffer.agent_rewards[: model.replay_buffer.size(), 0]
    scaled = venv.normalize_reward(agent_rewards)
    assert np.abs(agent_rewards).max() < 3 and np.isin(np.abs(scaled[agent_rewards != 0]), [venv.clip_reward]).all()


def test_reward_normalisation_still_serves_a_cooperative_task():
    venv = VecNormalize(DummyVecEnv([lambda: gym.make(SPREAD)]), norm_obs=False, norm_reward=True)
    MADDPG("MlpPolicy", venv, **SMALL).learn(40)


class EndsEarly(gym.Wrapper):
    """An outer wrapper that ends episodes itself (terminated=True) without touching the per-agent infos."""

    def reset(self, **kwargs):
        self.t = 0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.t += 1
        return obs, reward, terminated or self.t == 3, truncated and self.t != 3, info


def test_an_outer_termination_is_not_bootstrapped_through():
    model = MADDPG("MlpPolicy", DummyVecEnv([lambda: EndsEarly(gym.make(SPREAD))]), **{**SMALL, "learning_starts": 100})
    model.learn(9)
    dones = model.replay_buffer.agent_dones[:9, 0]
    assert not model.replay_buffer.agent_dones[:9].any(axis=(1, 2))[[0, 1, 3, 4, 6, 7]].any()
    np.testing.assert_array_equal(dones[[2, 5, 8]], np.ones((3, 3)))


def test_a_time_limit_is_still_bootstrapped_and_agent_terminations_kept():
    buffer = MultiAgentReplayBuffer(10, spaces.Box(-1, 1, (2, 3)), spaces.Box(-1, 1, (2, 1)), device="cpu")
    obs = np.zeros((1, 2, 3), np.float32)
    for truncated, terms in ((True, [False, False]), (True, [True, False])):
        info = {"agent_rewards": np.zeros(2), "agent_terminations": np.array(terms), "TimeLimit.truncated": truncated}
        buffer.add(obs, obs, np.zeros((1, 2, 1)), np.zeros(1), np.ones(1), [info])
    np.testing.assert_array_equal(buffer.agent_dones[:2, 0], [[0, 0], [1, 0]])


def test_evaluate_agents_acts_on_the_training_normalisation():
    venv = VecNormalize(DummyVecEnv([lambda: gym.make(SPREAD)]), norm_obs=True, norm_reward=False)
    model = MADDPG("MlpPolicy", venv, **SMALL)
    venv.obs_rms.mean[...], venv.obs_rms.var[...] = 0.5, 4.0
    seen, predict = [], model.predict

    def recording_predict(obs, **kwargs):
        seen.append(obs)
        return predict(obs, **kwargs)

    model.predict = recording_predict
    env = gym.make(SPREAD)
    evaluate_agents(model, env, n_episodes=1, seed=7)
    raw_first = gym.make(SPREAD).reset(seed=7)[0]
    np.testing.assert_allclose(seen[0], np.clip((raw_first - 0.5) / np.sqrt(4.0 + venv.epsilon), -10, 10), rtol=1e-6)
    assert venv.obs_rms.count < 10, "evaluation must not update the training statistics"


class DropoutEncoder(nn.Module):
    latent_dim = 8

    def __init__(self, in_dim):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(in_dim, 8), nn.Dropout(0.5))

    def forward(self, obs):
        return self.net(obs)


@pytest.mark.parametrize("train_encoder", [False, True])
def test_set_training_mode_reaches_the_observation_encoder(train_encoder):
    obs_dim = gym.make(SPREAD).observation_space.shape[1]
    policy_kwargs = dict(observation_encoder=DropoutEncoder(obs_dim), train_encoder=train_encoder)
    model = MADDPG("MlpPolicy", SPREAD, policy_kwargs=policy_kwargs, **SMALL)
    encoder = model.policy.observation_encoder
    model.policy.set_training_mode(True)
    assert encoder.training == train_encoder  # a frozen encoder never drops out
    model.policy.set_training_mode(False)
    assert not encoder.training
    obs = gym.make(SPREAD).reset(seed=0)[0]
    th.manual_seed(0)
    first, second = (model.predict(obs, deterministic=True)[0] for _ in range(2))
    np.testing.assert_array_equal(first, second)
