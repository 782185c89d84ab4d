import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_maddpg.common.buffers import MultiAgentReplayBuffer, MultiAgentReplayBufferSamples

OBS = spaces.Box(-1, 1, (3, 4), np.float32)
ACT = spaces.Box(-1, 1, (3, 2), np.float32)


def _info(rewards, terms, truncated=False):
    return {
        "agent_rewards": np.asarray(rewards, np.float32),
        "agent_terminations": np.asarray(terms),
        "TimeLimit.truncated": truncated,
    }


def _fill(buffer, n_steps, n_envs):
    for t in range(n_steps):
        obs = np.full((n_envs, 3, 4), t, np.float32)
        infos = [_info([t, -t, 10 * t + e], [False, t % 2 == 1, False]) for e in range(n_envs)]
        buffer.add(
            obs,
            obs + 1,
            np.full((n_envs, 3, 2), 0.5, np.float32),
            np.full(n_envs, t, np.float32),
            np.zeros(n_envs),
            infos,
        )


@pytest.mark.parametrize("n_envs", [1, 3])
def test_stores_per_agent_rewards_and_terminations(n_envs):
    buffer = MultiAgentReplayBuffer(100, OBS, ACT, device="cpu", n_envs=n_envs)
    _fill(buffer, 10, n_envs)
    np.random.seed(0)
    batch = buffer.sample(64)
    assert isinstance(batch, MultiAgentReplayBufferSamples)
    assert batch.observations.shape == (64, 3, 4) and batch.actions.shape == (64, 6)
    assert batch.agent_rewards.shape == (64, 3) and batch.agent_dones.shape == (64, 3)
    t = batch.observations[:, 0, 0]
    # The same index is drawn for every agent and every array.
    assert th.equal(batch.next_observations[:, 0, 0], t + 1)
    assert th.equal(batch.agent_rewards[:, 0], t) and th.equal(batch.agent_rewards[:, 1], -t)
    assert th.equal(batch.agent_dones[:, 1], (t % 2 == 1).float())
    assert batch.agent_dones[:, [0, 2]].sum() == 0
    assert batch.states is None


def test_timeouts_are_not_terminations():
    buffer = MultiAgentReplayBuffer(10, OBS, ACT, device="cpu")
    obs = np.zeros((1, 3, 4), np.float32)
    buffer.add(obs, obs, np.zeros((1, 6)), np.zeros(1), np.ones(1), [_info([0, 0, 0], [False] * 3, truncated=True)])
    batch = buffer.sample(4)
    assert batch.dones.sum() == 0 and batch.agent_dones.sum() == 0


def test_plain_env_infos_fall_back_to_the_team_reward():
    buffer = MultiAgentReplayBuffer(10, OBS, ACT, device="cpu")
    obs = np.zeros((1, 3, 4), np.float32)
    buffer.add(obs, obs, np.zeros((1, 6)), np.full(1, 2.0), np.ones(1), [{}])
    batch = buffer.sample(2)
    assert th.all(batch.agent_rewards == 2.0) and th.all(batch.agent_dones == 1.0)


def test_global_state_is_stored():
    buffer = MultiAgentReplayBuffer(10, OBS, ACT, device="cpu", state_dim=5)
    obs = np.zeros((1, 3, 4), np.float32)
    info = {**_info([0, 0, 0], [False] * 3), "state": np.arange(5.0), "next_state": np.arange(5.0) + 1}
    buffer.add(obs, obs, np.zeros((1, 6)), np.zeros(1), np.zeros(1), [info])
    batch = buffer.sample(3)
    assert th.equal(batch.states[0], th.arange(5.0)) and th.equal(batch.next_states[0], th.arange(5.0) + 1)


def test_optimize_memory_usage_keeps_next_observations():
    buffer = MultiAgentReplayBuffer(
        50, OBS, ACT, device="cpu", optimize_memory_usage=True, handle_timeout_termination=False
    )
    _fill(buffer, 20, 1)
    batch = buffer.sample(32)
    assert th.equal(batch.next_observations[:, 0, 0], batch.observations[:, 0, 0] + 1)


def test_vecnormalize_scales_agent_rewards_like_the_team_reward(tmp_path):
    import gymnasium as gym

    import sb3_maddpg  # noqa: F401

    venv = VecNormalize(DummyVecEnv([lambda: gym.make("sb3_maddpg/SimpleSpread-v0")]), norm_obs=False, norm_reward=True)
    venv.ret_rms.var[...] = 4.0
    buffer = MultiAgentReplayBuffer(10, OBS, ACT, device="cpu")
    obs = np.zeros((1, 3, 4), np.float32)
    buffer.add(obs, obs, np.zeros((1, 6)), np.full(1, 2.0), np.zeros(1), [_info([2.0, 4.0, -2.0], [False] * 3)])
    batch = buffer.sample(1, env=venv)
    assert th.allclose(batch.agent_rewards[0], th.tensor([1.0, 2.0, -1.0]), atol=1e-4)
    assert th.allclose(batch.rewards[0], th.tensor([1.0]), atol=1e-4)


@pytest.mark.parametrize("optimize_memory_usage", [False, True])
def test_a_sample_without_the_team_fields_draws_the_same_transitions(optimize_memory_usage):
    kwargs = dict(device="cpu", n_envs=3, optimize_memory_usage=optimize_memory_usage)
    if optimize_memory_usage:
        kwargs["handle_timeout_termination"] = False
    buffer = MultiAgentReplayBuffer(50, OBS, ACT, **kwargs)
    _fill(buffer, 20, 3)
    np.random.seed(0)
    full = buffer.sample(16)
    np.random.seed(0)
    agents_only = buffer.sample(16, team=False)
    assert agents_only.rewards is None and agents_only.dones is None and full.rewards is not None
    for name in ("observations", "actions", "next_observations", "agent_rewards", "agent_dones"):
        assert th.equal(getattr(agents_only, name), getattr(full, name)), name
    assert "_sample_team" not in vars(buffer)  # nothing of the call is kept (or saved with the buffer)


@pytest.mark.parametrize("env_id", ["sb3_maddpg/RoverDomain-v0", "sb3_maddpg/SimpleTag-v0"])
@pytest.mark.parametrize("handle_timeout_termination", [True, False])
def test_a_batched_step_is_stored_as_its_info_dicts_would_be(env_id, handle_timeout_termination):
    from sb3_maddpg import make_vec_env
    from sb3_maddpg.common.vec_env import BatchedInfos

    venv = make_vec_env(env_id, n_envs=3, seed=0, env_kwargs=dict(max_cycles=7))  # episodes end within the test
    venv.action_space.seed(0)
    state_dim = venv.agent_spec.state_dim
    buffers = [
        MultiAgentReplayBuffer(
            600,
            venv.observation_space,
            venv.action_space,
            n_envs=3,
            handle_timeout_termination=handle_timeout_termination,
            state_dim=state_dim,
        )
        for _ in range(2)
    ]
    obs, ended = venv.reset(), 0
    for _ in range(20):
        actions = np.stack([venv.action_space.sample() for _ in range(3)])
        next_obs, rewards, dones, infos = venv.step(actions)
        assert isinstance(infos, BatchedInfos)
        buffers[0].add(obs, next_obs, actions, rewards, dones, infos)
        buffers[1].add(obs, next_obs, actions, rewards, dones, [dict(info) for info in infos])  # a plain list
        obs, ended = next_obs, ended + int(dones.sum())
    assert ended > 0
    stored = ["agent_rewards", "agent_dones", "dones", "timeouts", *(["states", "next_states"] if state_dim else [])]
    for name in stored:
        np.testing.assert_array_equal(getattr(buffers[0], name), getattr(buffers[1], name), err_msg=name)
    assert buffers[0].agent_rewards[:20].any() or buffers[0].states[:20].any()  # the rover's rewards are sparse


@pytest.mark.parametrize("env_id", ["sb3_maddpg/RoverDomain-v0", "sb3_maddpg/SimpleTag-v0"])
def test_a_batched_step_given_as_arrays_is_stored_as_its_info_dicts(env_id):
    from sb3_maddpg import make_vec_env
    from sb3_maddpg.common.vec_env import BatchedInfos

    venv = make_vec_env(env_id, n_envs=3, seed=0, env_kwargs=dict(max_cycles=7))
    venv.action_space.seed(0)
    state_dim = venv.agent_spec.state_dim
    buffers = [
        MultiAgentReplayBuffer(600, venv.observation_space, venv.action_space, n_envs=3, state_dim=state_dim)
        for _ in range(2)
    ]
    obs = venv.reset()
    for _ in range(20):
        actions = np.stack([venv.action_space.sample() for _ in range(3)])
        next_obs, rewards, dones, infos = venv.step(actions)
        assert isinstance(infos, BatchedInfos)
        buffers[0].add(obs, next_obs, actions, rewards, dones, infos, agent_arrays=infos.arrays)
        buffers[1].add(obs, next_obs, actions, rewards, dones, list(infos))  # read dict by dict
        obs = next_obs
    stored = ["agent_rewards", "agent_dones", "dones", "timeouts", *(["states", "next_states"] if state_dim else [])]
    for name in stored:
        np.testing.assert_array_equal(getattr(buffers[0], name), getattr(buffers[1], name), err_msg=name)


def test_arrays_of_other_envs_or_agents_are_refused():
    from sb3_maddpg.common.buffers import AgentStepArrays

    buffer = MultiAgentReplayBuffer(10, OBS, ACT, device="cpu", n_envs=2)
    obs = np.zeros((2, 3, 4), np.float32)
    arrays = AgentStepArrays(np.zeros((2, 2), np.float32), np.zeros((2, 2), bool), np.zeros(2, bool))
    with pytest.raises(ValueError, match=r"shape \(2, 2\).*stores \(2, 3\)"):
        buffer.add(obs, obs, np.zeros((2, 6)), np.zeros(2), np.zeros(2), [{}, {}], agent_arrays=arrays)
    with pytest.raises(ValueError, match="got 1 info dicts; this buffer stores 2 envs"):
        buffer.add(obs, obs, np.zeros((2, 6)), np.zeros(2), np.zeros(2), [_info([0, 0, 0], [False] * 3)])


def test_sub_policies_are_an_argument_of_add_exactly_with_ensembles():
    infos = [_info([1, 2, 3], [False] * 3)]
    obs = np.zeros((1, 3, 4), np.float32)
    ensemble = MultiAgentReplayBuffer(10, OBS, ACT, device="cpu", n_sub_policies=3)
    ensemble.add(obs, obs, np.zeros((1, 6)), np.zeros(1), np.zeros(1), infos, sub_policies=np.array([[2, 0, 1]]))
    assert ensemble.sample(1).sub_policies.tolist() == [[2, 0, 1]]
    with pytest.raises(ValueError, match="takes sub_policies.*exactly when n_sub_policies > 1"):
        ensemble.add(obs, obs, np.zeros((1, 6)), np.zeros(1), np.zeros(1), infos)
    single = MultiAgentReplayBuffer(10, OBS, ACT, device="cpu")
    with pytest.raises(ValueError, match="takes sub_policies"):
        single.add(obs, obs, np.zeros((1, 6)), np.zeros(1), np.zeros(1), infos, sub_policies=np.zeros((1, 3), int))


@pytest.mark.parametrize("n_sub_policies", [1, 2])
def test_a_buffer_file_of_an_earlier_version_loads_without_its_current_sub_policies(tmp_path, n_sub_policies):
    from sb3_maddpg.common.persistence.replay_buffers import read_replay_buffer, write_replay_buffer

    buffer = MultiAgentReplayBuffer(10, OBS, ACT, device="cpu", n_sub_policies=n_sub_policies)
    sub_policies = np.ones((1, 3), np.int64) if n_sub_policies > 1 else None
    obs = np.zeros((1, 3, 4), np.float32)
    buffer.add(obs, obs, np.zeros((1, 6)), np.zeros(1), np.zeros(1), [_info([1, 2, 3], [False] * 3)], sub_policies)
    # Earlier versions kept the acting sub-policies on the buffer (None, or the last add's array), and saved them.
    buffer.current_sub_policies = sub_policies
    write_replay_buffer(buffer, tmp_path / "buffer.pkl")
    loaded, _ = read_replay_buffer(tmp_path / "buffer.pkl")
    assert "current_sub_policies" not in vars(loaded) and loaded.size() == 1
    np.testing.assert_array_equal(loaded.agent_rewards[0], [[1, 2, 3]])


def test_saving_the_buffer_of_a_model_without_an_env_says_what_to_do(tmp_path):
    from sb3_maddpg import MADDPG

    path = tmp_path / "model.zip"
    MADDPG("MlpPolicy", "sb3_maddpg/SimpleSpread-v0", batch_size=32, buffer_size=100).save(path)
    model = MADDPG.load(path)
    assert model.replay_buffer is None  # made when the model is given an env, not before
    with pytest.raises(ValueError, match="no replay buffer to save.*without an env"):
        model.save_replay_buffer(tmp_path / "buffer.pkl")
    assert not list(tmp_path.glob("buffer*"))
