"""Property tests (hypothesis) of the replay buffer and the joint-env adapter."""

import io

import numpy as np
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from pettingzoo.utils.env import ParallelEnv
from stable_baselines3.common.save_util import load_from_pkl, save_to_pkl

from sb3_maddpg.common.buffers import MultiAgentReplayBuffer
from sb3_maddpg.envs import JointEnv

FAST = settings(max_examples=40, deadline=None)
N_AGENTS, OBS_DIM, ACT_DIM = 3, 2, 2
OBS = spaces.Box(-np.inf, np.inf, (N_AGENTS, OBS_DIM), np.float32)
ACT = spaces.Box(-1, 1, (N_AGENTS, ACT_DIM), np.float32)


def _code(t: int, env: int) -> float:
    """What every array of step ``t`` in env ``env`` holds, so a sample shows where it came from."""
    return float(1000 * t + env)


def _fill(buffer: MultiAgentReplayBuffer, n_steps: int, flags: list[tuple[bool, bool, bool]]) -> None:
    """``flags[t % len(flags)]``: (done, time limit, agent 0 terminated) of step t, in every env."""
    n_envs = buffer.n_envs
    for t in range(n_steps):
        done, truncated, term = flags[t % len(flags)]
        codes = np.array([_code(t, e) for e in range(n_envs)], np.float32)
        obs = np.broadcast_to(codes[:, None, None], (n_envs, N_AGENTS, OBS_DIM)).copy()
        infos = [
            {
                "agent_rewards": np.array([c, -c, 2 * c], np.float32),
                "agent_terminations": np.array([term, False, False]),
                "TimeLimit.truncated": done and truncated,
            }
            for c in codes
        ]
        actions = np.broadcast_to((codes % 7 / 7)[:, None, None], (n_envs, N_AGENTS, ACT_DIM)).copy()
        # The next observation is the next step's, as an env's (the same env: 1000 more).
        buffer.add(obs, obs + 1000, actions, codes, np.full(n_envs, done), infos)


buffers = st.fixed_dictionaries(
    {
        "size": st.integers(2, 12),
        "n_envs": st.integers(1, 3),
        "n_steps": st.integers(1, 30),
        "optimize_memory_usage": st.booleans(),
        "flags": st.lists(st.tuples(st.booleans(), st.booleans(), st.booleans()), min_size=1, max_size=5),
    }
)


def _buffer(case) -> MultiAgentReplayBuffer:
    optimize = case["optimize_memory_usage"]
    buffer = MultiAgentReplayBuffer(
        case["size"] * case["n_envs"],
        OBS,
        ACT,
        device="cpu",
        n_envs=case["n_envs"],
        optimize_memory_usage=optimize,
        handle_timeout_termination=not optimize,
    )
    # Memory-efficient buffers never feed a done step's next observation (the next episode's reset
    # observation) into a target: the value ends there, so its "next observation" need not match.
    flags = [(False, False, term) for _, _, term in case["flags"]] if optimize else case["flags"]
    _fill(buffer, case["n_steps"], flags)
    return buffer


@FAST
@given(buffers)
def test_the_buffer_keeps_the_last_steps_at_their_index_after_wrapping(case):
    buffer = _buffer(case)
    size, n_steps = case["size"], case["n_steps"]
    assert buffer.size() == min(n_steps, size) and buffer.full == (n_steps >= size)
    # Memory-efficient: the oldest step's observation slot holds the newest step's next observation
    # (SB3 never samples that index).
    oldest = max(0, n_steps - size) + int(case["optimize_memory_usage"] and n_steps >= size)
    for t in range(oldest, n_steps):
        for env in range(case["n_envs"]):
            code = _code(t, env)
            assert (buffer.observations[t % size, env] == code).all()
            np.testing.assert_array_equal(buffer.agent_rewards[t % size, env], [code, -code, 2 * code])


@FAST
@given(buffers, st.integers(0, 2**16))
def test_a_sample_takes_every_array_from_one_step_of_one_env(case, seed):
    buffer = _buffer(case)
    np.random.seed(seed)
    batch = buffer.sample(16)
    observations, codes = batch.observations.numpy(), batch.observations[:, 0, 0].numpy()
    assert (observations == codes[:, None, None]).all()
    np.testing.assert_array_equal(batch.agent_rewards.numpy(), codes[:, None] * np.array([1, -1, 2], np.float32))
    np.testing.assert_array_equal(batch.rewards[:, 0].numpy(), codes)
    np.testing.assert_allclose(batch.actions.numpy(), np.repeat((codes % 7 / 7)[:, None], 6, 1), rtol=1e-6)
    np.testing.assert_array_equal(batch.next_observations[:, 0, 0].numpy(), codes + 1000)
    stored = {
        _code(t, e)
        for t in range(max(0, case["n_steps"] - case["size"]), case["n_steps"])
        for e in range(case["n_envs"])
    }
    assert set(codes.tolist()) <= stored


@FAST
@given(buffers)
def test_terminations_end_the_value_and_time_limits_do_not(case):
    buffer = _buffer(case)
    flags = case["flags"]
    for t in range(max(0, case["n_steps"] - case["size"]), case["n_steps"]):
        done, truncated, term = flags[t % len(flags)]
        if case["optimize_memory_usage"]:
            done = truncated = False  # as _buffer stored them
        ended = done and not truncated  # a termination of the whole team (SB3: done and not TimeLimit.truncated)
        expected = [float(term or ended), float(ended), float(ended)]
        for env in range(case["n_envs"]):
            np.testing.assert_array_equal(buffer.agent_dones[t % case["size"], env], expected)
            assert buffer.timeouts[t % case["size"], env] == float(done and truncated)


@FAST
@given(buffers, st.integers(0, 2**16))
def test_a_saved_buffer_loads_equal(case, seed):
    buffer = _buffer(case)
    stream = io.BytesIO()
    save_to_pkl(stream, buffer)
    stream.seek(0)
    loaded = load_from_pkl(stream)
    for name in ("observations", "actions", "rewards", "dones", "timeouts", "agent_rewards", "agent_dones"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(buffer, name))
    assert (loaded.pos, loaded.full, loaded.n_envs, loaded.n_agents) == (buffer.pos, buffer.full, buffer.n_envs, 3)
    np.random.seed(seed)
    first = buffer.sample(8)
    np.random.seed(seed)
    second = loaded.sample(8)
    for a, b in zip(first, second, strict=True):
        assert (a is None and b is None) or bool((a == b).all())


# -- JointEnv ----------------------------------------------------------------------------------------
class SpecEnv(ParallelEnv):
    """Agents of any sizes, answering with dicts in a shuffled order; it records the actions it gets."""

    metadata = {"name": "spec_env", "render_modes": []}

    def __init__(self, obs_dims, act_dims, discrete, rewards, order_seed):
        self.possible_agents = [f"agent_{i}" for i in range(len(obs_dims))]
        self.obs_dims, self.act_dims, self.discrete, self.reward_rows = obs_dims, act_dims, discrete, rewards
        self._order = np.random.default_rng(order_seed)
        self.received = []

    def observation_space(self, agent):
        return spaces.Box(-10, 10, (self.obs_dims[self.possible_agents.index(agent)],), np.float32)

    def action_space(self, agent):
        n = self.act_dims[self.possible_agents.index(agent)]
        return spaces.Discrete(n) if self.discrete else spaces.Box(-1, 1, (n,), np.float32)

    def _shuffled(self, make):
        agents = list(self.possible_agents)
        self._order.shuffle(agents)
        return {a: make(self.possible_agents.index(a)) for a in agents}

    def _obs(self):
        return self._shuffled(lambda i: np.full(self.obs_dims[i], i + 1 + self.t / 10, np.float32))

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return self._obs(), self._shuffled(lambda i: {})

    def step(self, actions):
        self.received.append(actions)
        row = self.reward_rows[self.t % len(self.reward_rows)]
        self.t += 1
        done = self.t >= len(self.reward_rows)
        rewards = self._shuffled(lambda i: row[i])
        return self._obs(), rewards, self._shuffled(lambda i: False), self._shuffled(lambda i: done), {}


@st.composite
def spec_envs(draw):
    n = draw(st.integers(2, 4))
    obs_dims = draw(st.lists(st.integers(1, 4), min_size=n, max_size=n))
    discrete = draw(st.booleans())
    act_dims = draw(st.lists(st.integers(2 if discrete else 1, 4), min_size=n, max_size=n))
    reward = st.floats(-100, 100, allow_nan=False, width=32)
    rewards = draw(st.lists(st.lists(reward, min_size=n, max_size=n), min_size=1, max_size=4))
    return SpecEnv(obs_dims, act_dims, discrete, rewards, draw(st.integers(0, 2**16)))


@FAST
@given(spec_envs(), st.sampled_from(["mean", "sum"]), st.integers(0, 2**16))
def test_the_joint_env_pads_orders_and_aggregates(par_env, team_reward, seed):
    env = JointEnv(par_env, team_reward=team_reward)
    spec, n = env.agent_spec, len(par_env.obs_dims)
    assert spec.names == tuple(par_env.possible_agents)
    assert spec.obs_dims == tuple(par_env.obs_dims) and spec.act_dims == tuple(par_env.act_dims)
    # Padding: agent i's row holds its own values first (in agent order, whatever the dict order), zeros after;
    # the space bounds the padding to [0, 0].
    obs, _ = env.reset(seed=seed)
    real = np.arange(spec.max_obs_dim)[None, :] < np.array(spec.obs_dims)[:, None]
    assert obs.shape == (n, spec.max_obs_dim) and env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs[real], np.repeat(np.arange(1, n + 1), spec.obs_dims))
    assert (obs[~real] == 0).all() and (env.observation_space.low[~real] == 0).all()
    assert (env.observation_space.high[~real] == 0).all()
    env.action_space.seed(seed)
    returns = np.zeros(n)
    for step, row in enumerate(par_env.reward_rows):
        action = env.action_space.sample()
        obs, team, terminated, truncated, info = env.step(action)
        received = par_env.received[-1]
        for i, agent in enumerate(spec.names):  # each agent got its own row, padding cut off
            if par_env.discrete:
                assert received[agent] == action[i]
            else:
                np.testing.assert_array_equal(received[agent], action[i, : spec.act_dims[i]])
        np.testing.assert_array_equal(info["agent_rewards"], np.float32(row))
        aggregate = np.sum if team_reward == "sum" else np.mean
        assert np.isclose(team, aggregate(np.array(row, np.float64)), rtol=1e-6, atol=1e-4)
        returns += np.float32(row)
        assert not terminated and truncated == (step == len(par_env.reward_rows) - 1)
    np.testing.assert_allclose(info["agent_episode_returns"], returns, rtol=1e-5, atol=1e-3)
