"""Every constructor and learn() argument is checked when it is given, with the fix in the message."""

import math

import gymnasium as gym
import numpy as np
import pytest
from conftest import SPEAKER_LISTENER, SPREAD
from gymnasium import spaces
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.buffers import MultiAgentReplayBuffer, check_replay_buffer_fits
from sb3_maddpg.common.validation import SCHEDULE_PROBES

SMALL = dict(buffer_size=100, learning_starts=10, batch_size=8, seed=0)

BAD_ARGUMENTS = [
    (dict(max_grad_norm=-1), r"max_grad_norm=-1 .*> 0.*None for no clipping"),
    (dict(max_grad_norm=0), r"max_grad_norm=0 "),
    (dict(max_grad_norm=math.nan), r"max_grad_norm=nan "),
    (dict(batch_size=0), r"batch_size=0 .*at least 1"),
    (dict(batch_size=2.5), r"batch_size=2.5 "),
    (dict(batch_size=True), r"batch_size=True \(bool\)"),
    (dict(gumbel_temperature=math.nan), r"gumbel_temperature=nan .*progress_remaining=1"),
    (dict(gumbel_temperature=0.0), r"gumbel_temperature=0.0 "),
    (dict(gumbel_temperature="lin_1.0"), r"gumbel_temperature='lin_1.0' .*progress_remaining=0 it is 0.0.*lin_1.0_0.1"),
    (dict(gumbel_temperature="lin_1.0_-0.5"), r"gumbel_temperature='lin_1.0_-0.5' "),
    (dict(gumbel_temperature="cosine_1"), r"gumbel_temperature='cosine_1' is not a schedule"),
    (dict(gumbel_temperature=lambda p: 1 / (p - 0.5)), r"gumbel_temperature=.*fails at progress_remaining=0.5"),
    (dict(policy_kwargs=dict(net_arch=[0])), r"net_arch'\]=\[0\] .*positive layer sizes"),
    (dict(policy_kwargs=dict(net_arch=[64, -1])), r"net_arch'\]=\[64, -1\]"),
    (dict(policy_kwargs=dict(net_arch=dict(pi=[64], qf=[0]))), r"net_arch"),
    (dict(policy_kwargs=dict(net_arch=dict(actor=[64]))), r"unknown keys \['actor'\]"),
    (dict(policy_kwargs=dict(net_arch="64,64")), r"net_arch"),
    (dict(tau=5), r"tau=5 .*\(0, 1\]"),
    (dict(tau=0), r"tau=0 "),
    (dict(tau=math.nan), r"tau=nan "),
    (dict(gamma=1.5), r"gamma=1.5 .*\[0, 1\]"),
    (dict(gamma=-0.1), r"gamma=-0.1 "),
    (dict(learning_rate=0), r"learning_rate=0 .*> 0 at the start"),
    (dict(learning_rate=-1e-3), r"learning_rate=-0.001 "),
    (dict(learning_rate=math.inf), r"learning_rate=inf "),
    (dict(learning_rate="lin_1e-3_-1e-3"), r"learning_rate='lin_1e-3_-1e-3' .*progress_remaining="),
    (dict(buffer_size=0), r"buffer_size=0 "),
    (dict(learning_starts=-1), r"learning_starts=-1 "),
    (dict(train_freq=0), r"train_freq=0 .*integer >= 1"),
    (dict(train_freq=(2, "epoch")), r"train_freq=\(2, 'epoch'\) .*'step' or 'episode'"),
    (dict(train_freq=(0, "episode")), r"train_freq=\(0, 'episode'\)"),
    (dict(train_freq=[2, "step"]), r"train_freq=\[2, 'step'\] .*a tuple"),
    (dict(buffer_size=100.0), r"buffer_size=100.0 "),
    (dict(gradient_steps=0), r"gradient_steps=0 .*-1 for as many"),
    (dict(gradient_steps=-2), r"gradient_steps=-2 "),
    (dict(exploration_noise=-0.1), r"exploration_noise=-0.1 "),
    (dict(actor_reg=math.nan), r"actor_reg=nan "),
    (dict(stats_window_size=0), r"stats_window_size=0 "),
    (dict(target_policy_noise=math.nan), r"target_policy_noise=nan "),
    (dict(target_noise_clip=math.inf), r"target_noise_clip=inf "),
    (dict(inference_entropy_weight=-1.0), r"inference_entropy_weight=-1.0 "),
    (dict(replay_buffer_class=ReplayBuffer), r"replay_buffer_class=.*ReplayBuffer.*MultiAgentReplayBuffer"),
    (dict(replay_buffer_class="MultiAgentReplayBuffer"), r"replay_buffer_class='MultiAgentReplayBuffer' "),
    (dict(replay_buffer_kwargs=[("n_agents", 3)]), r"replay_buffer_kwargs=.*a dict"),
    (dict(optimize_memory_usage="yes"), r"optimize_memory_usage='yes' .*True or False"),
    (dict(optimize_memory_usage=True), r"optimize_memory_usage=True .*handle_timeout_termination=False"),
    (dict(policy_kwargs=[("net_arch", [64])]), r"policy_kwargs=.*a dict"),
]


@pytest.mark.parametrize("algorithm", [MADDPG, IDDPG])
@pytest.mark.parametrize(
    ("arguments", "message"), BAD_ARGUMENTS, ids=[f"{i}-{'-'.join(a)}" for i, (a, _) in enumerate(BAD_ARGUMENTS)]
)
def test_bad_arguments_are_refused_at_construction(algorithm, arguments, message):
    with pytest.raises(ValueError, match=message):
        algorithm("MlpPolicy", SPREAD, **{**SMALL, **arguments})


@pytest.mark.parametrize(
    "arguments",
    [
        dict(learning_rate="lin_1e-3"),  # rl-zoo3's form reaches 0 at the end: legal
        dict(learning_rate=lambda progress: 1e-3 * progress),
        dict(gumbel_temperature="lin_1.0_0.1"),
        dict(gumbel_temperature="exp_1.0_0.5"),
        dict(max_grad_norm=None),
        dict(gamma=1.0, tau=1.0, learning_starts=0, gradient_steps=-1, train_freq=(1, "episode")),
        dict(batch_size=np.int64(8), train_freq=(2, "step")),
        dict(policy_kwargs=dict(net_arch=[])),
        dict(policy_kwargs=dict(net_arch=dict(pi=[16], qf=[32, 32]))),
        dict(optimize_memory_usage=True, replay_buffer_kwargs=dict(handle_timeout_termination=False)),
    ],
)
def test_good_arguments_still_work(arguments):
    MADDPG("MlpPolicy", SPREAD, **{**SMALL, **arguments}).learn(20)


def test_a_schedule_is_probed_from_start_to_end():
    seen = []
    MADDPG("MlpPolicy", SPREAD, gumbel_temperature=lambda progress: seen.append(progress) or 1.0, **SMALL)
    assert seen[: len(SCHEDULE_PROBES)] == list(SCHEDULE_PROBES)
    assert SCHEDULE_PROBES[0] == 1.0 and SCHEDULE_PROBES[-1] == 0.0


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (dict(total_timesteps=-5), r"total_timesteps=-5 "),
        (dict(total_timesteps=10.5), r"total_timesteps=10.5 "),
        (dict(total_timesteps=10, log_interval=0), r"log_interval=0 .*None for never"),
    ],
)
def test_bad_learn_arguments_are_refused_before_any_step(arguments, message):
    model = MADDPG("MlpPolicy", SPREAD, **SMALL)
    with pytest.raises(ValueError, match=message):
        model.learn(**arguments)
    assert model.num_timesteps == 0


def test_action_noise_is_refused_with_simplex_and_discrete_actions():
    noise = NormalActionNoise(np.zeros((2, 5)), np.ones((2, 5)))
    with pytest.raises(ValueError, match="(?s)action_noise=.*Gumbel sampling.*action_noise=None"):
        MADDPG("MlpPolicy", SPEAKER_LISTENER, action_noise=noise, policy_kwargs=dict(simplex_actions=True), **SMALL)
    discrete = gym.make(SPREAD, continuous_actions=False)
    with pytest.raises(ValueError, match="action_noise=.*Gumbel sampling"):
        MADDPG("MlpPolicy", discrete, action_noise=NormalActionNoise(np.zeros(3), np.ones(3)), **SMALL)
    with pytest.raises(ValueError, match=r"its mean has shape \(2,\), the joint action \(3, 5\)"):
        MADDPG("MlpPolicy", SPREAD, action_noise=NormalActionNoise(np.zeros(2), np.ones(2)), **SMALL)
    with pytest.raises(ValueError, match="an SB3 ActionNoise"):
        MADDPG("MlpPolicy", SPREAD, action_noise=0.1, **SMALL)
    # An explicit noise of the joint action's shape on tanh actions is still used.
    model = MADDPG("MlpPolicy", SPREAD, action_noise=NormalActionNoise(np.zeros((3, 5)), np.ones((3, 5))), **SMALL)
    assert model.action_noise is not None


def test_optimize_memory_usage_ends_the_value_at_time_limits():
    """Without a final observation a truncated step must not bootstrap from the next episode's start."""
    obs_space, act_space = spaces.Box(-1, 1, (2, 3), np.float32), spaces.Box(-1, 1, (2, 1), np.float32)
    buffer = MultiAgentReplayBuffer(
        20, obs_space, act_space, device="cpu", optimize_memory_usage=True, handle_timeout_termination=False
    )
    info = {"agent_rewards": np.zeros(2, np.float32), "agent_terminations": np.zeros(2, bool)}
    for t in range(6):
        truncated = t == 3
        obs = np.full((1, 2, 3), t, np.float32)
        buffer.add(obs, obs + 1, np.zeros((1, 2, 1)), np.zeros(1), np.array([truncated]),
                   [{**info, "TimeLimit.truncated": truncated}])  # fmt: skip
    assert buffer.agent_dones[3, 0].tolist() == [1.0, 1.0]
    assert buffer.agent_dones[[0, 1, 2, 4], 0].sum() == 0
    with pytest.raises(ValueError, match="handle_timeout_termination=False"):
        MultiAgentReplayBuffer(20, obs_space, act_space, device="cpu", optimize_memory_usage=True)


def test_a_replay_buffer_of_other_agents_is_a_clear_error():
    three = MADDPG("MlpPolicy", SPREAD, **SMALL)
    four = MADDPG("MlpPolicy", gym.make(SPREAD, N=4), **SMALL)
    check_replay_buffer_fits(three.replay_buffer, three)
    with pytest.raises(ValueError, match="does not fit this model: it holds 3 agents, the model has 4"):
        check_replay_buffer_fits(three.replay_buffer, four)
    discrete = MADDPG("MlpPolicy", gym.make(SPREAD, continuous_actions=False), **SMALL)
    with pytest.raises(ValueError, match="its actions are Box"):
        check_replay_buffer_fits(three.replay_buffer, discrete)
    with pytest.raises(ValueError, match="not a MultiAgentReplayBuffer"):
        check_replay_buffer_fits(ReplayBuffer(10, three.observation_space, three.action_space), three)
    two_envs = MADDPG("MlpPolicy", make_vec_env(SPREAD, n_envs=2), **SMALL)
    with pytest.raises(
        ValueError, match="buffer.pkl does not fit this model: it was filled by 1 envs, the model steps 2"
    ):
        check_replay_buffer_fits(three.replay_buffer, two_envs, source="buffer.pkl")
    ensemble = MADDPG("MlpPolicy", SPREAD, n_sub_policies=2, **SMALL)
    with pytest.raises(ValueError, match="it keeps 1 sub-policies per agent, the model has 2"):
        check_replay_buffer_fits(three.replay_buffer, ensemble)
