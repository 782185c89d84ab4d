"""Simplex actions: Box(0, 1) actions as probability vectors, as the paper's released code acts on MPE."""

import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER
from stable_baselines3.common.logger import configure

from sb3_maddpg import IDDPG, MADDPG

FAST = dict(learning_starts=64, batch_size=32, buffer_size=2000, seed=0)
SIMPLEX = dict(policy_kwargs=dict(simplex_actions=True))
REAL_DIMS = (3, 5)  # speaker, listener


def _real_parts(actions: np.ndarray) -> list[np.ndarray]:
    """Each agent's real action dims, ``(rows, dim)``."""
    return [actions[:, i, :dim] for i, dim in enumerate(REAL_DIMS)]


def _actor_logits(model, obs: np.ndarray) -> list[np.ndarray]:
    with th.no_grad():
        features = model.policy.features(th.as_tensor(obs, dtype=th.float32))
        outputs = model.actor(features).transpose(0, 1).numpy()
    return _real_parts(outputs)


@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_deterministic_actions_are_the_softmax_of_the_actor_logits(algo):
    model = algo("MlpPolicy", SPEAKER_LISTENER, **SIMPLEX, **FAST).learn(200)
    obs = model.env.reset()
    actions, _ = model.predict(obs, deterministic=True)
    for action, logits in zip(_real_parts(actions), _actor_logits(model, obs), strict=True):
        expected = np.exp(logits - logits.max(-1, keepdims=True))
        np.testing.assert_allclose(action, expected / expected.sum(-1, keepdims=True), atol=1e-5)


def test_stochastic_actions_are_gumbel_softmax_samples_at_the_algorithms_temperature():
    model = MADDPG("MlpPolicy", SPEAKER_LISTENER, **SIMPLEX, **FAST, gumbel_temperature=0.05)
    obs = np.repeat(model.env.reset(), 500, axis=0)
    actions, _ = model.predict(obs, deterministic=False)
    deterministic, _ = model.predict(obs, deterministic=True)
    for sample, mean in zip(_real_parts(actions), _real_parts(deterministic), strict=True):
        np.testing.assert_allclose(sample.sum(-1), 1.0, atol=1e-5)
        assert (sample >= 0).all()
        assert np.median(sample.max(-1)) > 0.99  # temperature 0.05: nearly one-hot
        # the argmax follows the categorical softmax(logits): its frequencies match the probabilities
        frequencies = np.bincount(sample.argmax(-1), minlength=sample.shape[1]) / len(sample)
        np.testing.assert_allclose(frequencies, mean[0], atol=0.08)
    model.temperature_schedule = lambda progress: 5.0
    model._on_step()
    hot, _ = model.predict(obs, deterministic=False)
    assert np.median(_real_parts(hot)[1].max(-1)) < 0.9  # the policy uses the algorithm's current temperature


def test_simplex_actions_explore_without_gaussian_noise_and_log_the_temperature():
    model = MADDPG("MlpPolicy", SPEAKER_LISTENER, **SIMPLEX, **FAST, exploration_noise=0.3)
    assert model.action_noise is None
    model.learn(200)
    stored = model.replay_buffer.actions[100:200].reshape(100, 2, -1)  # the [-1, 1] scale of the buffer
    for part in _real_parts((stored + 1.0) / 2.0):
        np.testing.assert_allclose(part.sum(-1), 1.0, atol=1e-5)
    assert np.all(stored[:, 0, 3:] == 0.0)  # the speaker's padded dims
    assert "train/temperature" in model.logger.name_to_value
    assert MADDPG("MlpPolicy", SPEAKER_LISTENER, **FAST, exploration_noise=0.3).action_noise is not None


def test_the_critics_see_simplex_actions_and_the_actor_gets_their_gradient():
    model = MADDPG("MlpPolicy", SPEAKER_LISTENER, **SIMPLEX, **FAST).learn(100)
    policy = model.policy
    data = model.replay_buffer.sample(32)
    outputs = model.actor(data.observations).detach().requires_grad_(True)
    actions = policy.differentiable_actions(outputs, 1.0, "soft")  # (N, B, A)
    for part, dim in zip(actions, REAL_DIMS, strict=True):
        th.testing.assert_close(((part[:, :dim] + 1.0) / 2.0).sum(-1), th.ones(32))
        assert th.all(part[:, dim:] == 0.0)
    context = policy.critic.context(data.observations, data.states)
    q = model.critic(context, policy.buffer_actions(data.actions), own_actions=actions)
    q[0].sum().backward()
    assert outputs.grad[:, :, : max(REAL_DIMS)].abs().sum() > 0
    assert th.all(outputs.grad[0, :, 3:] == 0.0)  # padded logits get no gradient


def test_simplex_actions_ignore_target_policy_smoothing():
    model = MADDPG("MlpPolicy", SPEAKER_LISTENER, **SIMPLEX, **FAST, target_policy_noise=0.2).learn(100)
    batch = model.replay_buffer.sample(32)
    model.replay_buffer.sample = lambda *args, **kwargs: batch
    model.set_logger(configure(None, []))
    th.manual_seed(1)
    model.train(1, 32)
    smoothed = model.logger.name_to_value["train/critic_loss"]
    reference = MADDPG("MlpPolicy", SPEAKER_LISTENER, **SIMPLEX, **FAST).learn(100)
    reference.replay_buffer.sample = lambda *args, **kwargs: batch
    reference.set_logger(configure(None, []))
    th.manual_seed(1)
    reference.train(1, 32)
    assert smoothed == reference.logger.name_to_value["train/critic_loss"]


def test_save_and_load_keep_simplex_actions_and_the_temperature(tmp_path):
    model = MADDPG("MlpPolicy", SPEAKER_LISTENER, **SIMPLEX, **FAST, gumbel_temperature="lin_1.0_0.2").learn(100)
    model.save(tmp_path / "model.zip")
    loaded = MADDPG.load(tmp_path / "model.zip")
    assert loaded.policy.simplex_actions
    loaded.predict(model.env.reset(), deterministic=False)
    assert loaded.policy.temperature == pytest.approx(model.temperature) and model.temperature < 0.3
    obs = model.env.reset()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize(
    ("env_id", "kwargs", "message"),
    [
        ("sb3_maddpg/RoverDomain-v0", {}, "needs every agent's actions in Box\\(0, 1\\)"),
        (SPEAKER_LISTENER, dict(env_kwargs=dict(continuous_actions=False)), "Discrete actions"),
        (SPEAKER_LISTENER, dict(infer_policies=True), "infer_policies=True"),
    ],
)
def test_bad_simplex_configurations_get_clear_errors(env_id, kwargs, message):
    import gymnasium as gym

    env = gym.make(env_id, **kwargs.pop("env_kwargs", {}))
    with pytest.raises(ValueError, match=message):
        MADDPG("MlpPolicy", env, **SIMPLEX, **FAST, **kwargs)
