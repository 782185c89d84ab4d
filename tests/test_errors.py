"""Bad input gets a clear error naming the problem and the fix."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import SPEAKER_LISTENER, SPREAD
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from sb3_maddpg import IDDPG, MADDPG, MATD3
from sb3_maddpg.envs import AgentSpec, JointEnv

FAST = dict(learning_starts=20, batch_size=16, buffer_size=500, seed=0)


class TinyParallelEnv(ParallelEnv):
    """A configurable two-agent env for the error paths."""

    metadata = {"name": "tiny", "render_modes": []}

    def __init__(self, n_agents=2, action_space=None, nan_agent=None, leave_at=None, obs_space=None):
        self.possible_agents = [f"a_{i}" for i in range(n_agents)]
        self._act = action_space or spaces.Box(-1, 1, (2,), np.float32)
        self._obs = obs_space or spaces.Box(-1, 1, (3,), np.float32)
        self.nan_agent, self.leave_at = nan_agent, leave_at

    def observation_space(self, agent):
        return self._obs

    def action_space(self, agent):
        return self._act

    def _obs_for(self, agents):
        out = {a: np.zeros(3, np.float32) for a in agents}
        if self.nan_agent is not None and self.t >= 2:
            out[self.nan_agent][0] = np.nan
        return out

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return self._obs_for(self.agents), {a: {} for a in self.agents}

    def step(self, actions):
        self.t += 1
        if self.leave_at is not None and self.t >= self.leave_at:
            self.agents = self.agents[:1]
        agents = self.agents
        done = self.t >= 10
        return (
            self._obs_for(agents),
            dict.fromkeys(agents, 0.0),
            dict.fromkeys(agents, False),
            dict.fromkeys(agents, done),
            {a: {} for a in agents},
        )


def test_single_agent_env():
    with pytest.raises(ValueError, match="at least two.*TD3"):
        JointEnv(TinyParallelEnv(n_agents=1))


class JointBoxEnv(gym.Env):
    """A gym env with joint spaces of its own (no JointEnv): ``(n_agents, obs_dim)`` observations."""

    def __init__(self, observation_space, action_space):
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, seed=None, options=None):
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        return np.zeros(self.observation_space.shape, np.float32), 0.0, False, False, {}


def test_an_env_of_no_agents_is_named_not_an_empty_max():
    """0 agents gave "max() arg is an empty sequence" from deep in the policy's construction."""
    with pytest.raises(ValueError, match="TinyParallelEnv has no agents: its possible_agents is empty. Set"):
        JointEnv(TinyParallelEnv(n_agents=0))
    no_agents = r"The env has 0 agents: the joint spaces' first axis .* Give the env its agents"
    with pytest.raises(ValueError, match=no_agents):
        AgentSpec.from_spaces(spaces.Box(-1, 1, (0, 3)), spaces.Box(-1, 1, (0, 2)))
    with pytest.raises(ValueError, match=no_agents):
        AgentSpec.from_spaces(spaces.Box(-1, 1, (0, 3)), spaces.MultiDiscrete(np.zeros(0, dtype=np.int64)))
    with pytest.raises(ValueError, match=no_agents):
        AgentSpec((), (), (), False, ())
    for algorithm in (MADDPG, IDDPG, MATD3):
        for action_space in (spaces.Box(-1, 1, (0, 2)), spaces.MultiDiscrete(np.zeros(0, dtype=np.int64))):
            with pytest.raises(ValueError, match=no_agents):
                algorithm("MlpPolicy", JointBoxEnv(spaces.Box(-1, 1, (0, 3)), action_space), **FAST)


def test_single_agent_gym_env_is_refused_by_the_algorithm():
    with pytest.raises(ValueError, match="Box\\(n_agents, obs_dim\\)"):
        MADDPG("MlpPolicy", gym.make("Pendulum-v1"))


def test_unsupported_action_space():
    with pytest.raises(ValueError, match="only Box and Discrete"):
        JointEnv(TinyParallelEnv(action_space=spaces.MultiBinary(3)))


def test_unsupported_observation_space():
    with pytest.raises(ValueError, match="only Box observations"):
        JointEnv(TinyParallelEnv(obs_space=spaces.Discrete(4)))


def test_agents_leaving_mid_episode():
    env = JointEnv(TinyParallelEnv(leave_at=3))
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match=r"changed agents mid-episode \(missing \['a_1'\]"):
        for _ in range(5):
            env.step(env.action_space.sample())


def test_nan_observation_names_the_agent():
    env = JointEnv(TinyParallelEnv(nan_agent="a_1"))
    env.reset(seed=0)
    env.step(env.action_space.sample())
    with pytest.raises(ValueError, match="NaN or inf observation for agent 'a_1'"):
        env.step(env.action_space.sample())


def test_nan_reaching_the_learner_names_the_agent():
    env = JointEnv(TinyParallelEnv(nan_agent="a_0"), check_finite=False)
    with pytest.raises(ValueError, match="agent 'a_0'.*VecCheckNan"):
        MADDPG("MlpPolicy", env, **FAST).learn(30)


def test_loading_onto_an_env_with_other_agents(tmp_path):
    MADDPG("MlpPolicy", gym.make(SPREAD), **FAST).save(tmp_path / "m")
    with pytest.raises(ValueError, match="trained with 3 agents, the env has 4"):
        MADDPG.load(tmp_path / "m", env=gym.make(SPREAD, N=4))
    with pytest.raises(ValueError, match="discrete versus continuous"):
        MADDPG.load(tmp_path / "m", env=gym.make(SPREAD, continuous_actions=False))


def test_set_env_with_other_agents(tmp_path):
    model = MADDPG("MlpPolicy", gym.make(SPEAKER_LISTENER), **FAST)
    model.save(tmp_path / "m")
    with pytest.raises(ValueError, match="does not fit the env"):
        MADDPG.load(tmp_path / "m", env=gym.make(SPREAD))


@pytest.mark.parametrize("damage", ["truncate", "garbage", "missing"])
def test_corrupt_model_file(tmp_path, damage):
    MADDPG("MlpPolicy", gym.make(SPREAD), **FAST).save(tmp_path / "m")
    path = tmp_path / "m.zip"
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    elif damage == "garbage":
        path.write_bytes(b"not a model")
    else:
        path.unlink()
    error = FileNotFoundError if damage == "missing" else ValueError
    with pytest.raises(error, match="truncated or corrupt|No saved model"):
        MADDPG.load(path)


def test_bad_hyperparameters():
    with pytest.raises(ValueError, match="gumbel_estimator"):
        MADDPG("MlpPolicy", SPREAD, gumbel_estimator="hard")
    with pytest.raises(ValueError, match="noise_type"):
        MADDPG("MlpPolicy", SPREAD, noise_type="pink")
    with pytest.raises(ValueError, match="critic_input"):
        MADDPG("MlpPolicy", SPREAD, policy_kwargs=dict(critic_input="everything"))
