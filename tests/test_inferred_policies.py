"""Inferring the other agents' policies: the fit, the critic target that uses it, its logs, saving."""

import copy
import math

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD
from stable_baselines3.common.logger import configure

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.evaluation import evaluate_agents
from sb3_maddpg.maddpg import opponent_models

FAST = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0)


def test_one_member_per_ordered_pair_of_agents():
    observers, others = opponent_models.agent_pairs(3)
    assert observers.tolist() == [0, 0, 1, 1, 2, 2] and others.tolist() == [1, 2, 0, 2, 0, 1]
    continuous = MADDPG("MlpPolicy", SPREAD, infer_policies=True, **FAST).policy
    assert continuous.inferred.net[0].weight.shape == (6, 18, 64)
    assert continuous.inferred.net[-1].weight.shape == (6, 64, 2 * 5)  # Gaussian mean and log-std
    discrete = MADDPG("MlpPolicy", gym.make(SPREAD, continuous_actions=False), infer_policies=True, **FAST)
    assert discrete.policy.inferred.net[-1].weight.shape == (6, 64, 5)  # logits
    assert not hasattr(MADDPG("MlpPolicy", SPREAD, **FAST).policy, "inferred")


def test_the_model_of_agent_j_reads_agent_js_observation():
    policy = MADDPG("MlpPolicy", SPREAD, infer_policies=True, **FAST).policy
    features = th.randn(4, 3, 18, requires_grad=True)
    outputs = policy.inferred(features)
    assert outputs.shape == (6, 4, 10)
    outputs[2].sum().backward()  # pair (1, 0): agent 1's model of agent 0
    assert features.grad[:, 0].abs().sum() > 0 and features.grad[:, 1:].abs().sum() == 0


def test_gaussian_log_prob_and_entropy_by_hand():
    mean_pre, log_std = th.tensor([0.5, 0.0]), th.tensor([-1.0, 0.3])
    outputs = th.cat([mean_pre, log_std]).view(1, 1, 4)
    action = th.tensor([0.2, 0.9]).view(1, 1, 2)
    mask = th.tensor([[[True, False]]])  # only the first dim is real
    log_prob, entropy = opponent_models.log_prob_and_entropy(outputs, action, mask, discrete=False)
    mu, sigma = math.tanh(0.5), math.exp(-1.0)
    expected = -0.5 * ((0.2 - mu) / sigma) ** 2 - math.log(sigma) - 0.5 * math.log(2 * math.pi)
    assert log_prob.item() == pytest.approx(expected, rel=1e-5)
    assert entropy.item() == pytest.approx(0.5 * math.log(2 * math.pi * math.e * sigma**2), rel=1e-5)


def test_categorical_log_prob_entropy_and_kl_by_hand():
    logits = th.log(th.tensor([0.5, 0.25, 0.25, 0.3])).view(1, 1, 4)
    mask = th.tensor([[[True, True, True, False]]])  # the last action is padding
    action = th.tensor([0.0, 1.0, 0.0, 0.0]).view(1, 1, 4)
    log_prob, entropy = opponent_models.log_prob_and_entropy(logits, action, mask, discrete=True)
    assert log_prob.item() == pytest.approx(math.log(0.25), rel=1e-5)
    assert entropy.item() == pytest.approx(-(0.5 * math.log(0.5) + 2 * 0.25 * math.log(0.25)), rel=1e-5)
    true = th.log(th.tensor([0.25, 0.5, 0.25, 0.9])).view(1, 1, 4)
    kl = opponent_models.approximation_error(logits, true, mask, discrete=True)
    assert kl.item() == pytest.approx(0.25 * math.log(0.5) + 0.5 * math.log(2), rel=1e-5)


def test_each_critic_sees_its_own_models_of_the_others():
    policy = MADDPG("MlpPolicy", SPREAD, infer_policies=True, **FAST).policy
    features = th.randn(4, 3, 18)
    own = th.full((4, 3, 5), 7.0)  # the agents' own (target) actions, out of the models' [-1, 1] range
    joint = policy.inferred.joint_actions(features, own, temperature=1.0, estimator="soft")
    assert joint.shape == (3, 4, 3, 5)
    modelled = th.tanh(policy.inferred(features)[..., :5])
    for pair, (i, j) in enumerate(zip([0, 0, 1, 1, 2, 2], [1, 2, 0, 2, 0, 1], strict=True)):
        assert th.all(joint[i, :, i] == 7.0)  # critic i keeps its own agent's action
        assert th.allclose(joint[i, :, j], modelled[pair])
    q = policy.critic_target.forward_per_critic_actions(policy.critic.context(features, None), joint)
    assert q.shape == (1, 3, 4)


def test_critic_target_uses_the_models_not_the_true_policies():
    model = MADDPG("MlpPolicy", SPREAD, infer_policies=True, **{**FAST, "learning_starts": 200}).learn(100)
    model.set_logger(configure(None, []))

    optimizers = [model.actor.optimizer, model.critic.optimizer, model.policy.inferred.optimizer]

    def critic_after_one_step() -> th.Tensor:
        state = copy.deepcopy(model.policy.state_dict())
        optimizer_states = [copy.deepcopy(optimizer.state_dict()) for optimizer in optimizers]
        th.manual_seed(0), np.random.seed(0)
        model.train(1, 32)
        after = model.critic.qf[0].weight.detach().clone()
        model.policy.load_state_dict(state)
        for optimizer, optimizer_state in zip(optimizers, optimizer_states, strict=True):
            optimizer.load_state_dict(optimizer_state)
        return after

    reference = critic_after_one_step()
    # Changing the other agents' true target actors must not change the critic update...
    with th.no_grad():
        for member in (0, 1):
            model.actor_target.mu[-1].bias[member] += 5.0
    changed_actors = critic_after_one_step()
    with th.no_grad():
        for member in (0, 1):
            model.actor_target.mu[-1].bias[member] -= 5.0
        # ... but changing the models of the others does.
        model.policy.inferred_target.net[-1].bias += 5.0
    changed_models = critic_after_one_step()
    # Critic 2's target reads agent 2's own target actor only; critics 0 and 1 read actor 0 or 1 as their own.
    assert th.allclose(changed_actors[2], reference[2])
    assert not th.allclose(changed_models[2], reference[2])


def test_fit_approaches_fixed_true_policies_and_is_logged(continuous):
    env = gym.make(SPEAKER_LISTENER, continuous_actions=continuous)
    model = MADDPG("MlpPolicy", env, infer_policies=True, learning_starts=0, batch_size=64, seed=0)
    model.actor.optimizer.step = lambda: None  # the true policies stay fixed, so the models have a still target
    with th.no_grad():  # ... and far from the untrained models' uniform or zero-mean guess
        model.actor.mu[-1].bias.copy_(
            2.0 * th.randn(model.actor.mu[-1].bias.shape, generator=th.Generator().manual_seed(0))
        )
    policy, buffer = model.policy, model.replay_buffer

    def error() -> float:
        features = policy.features(buffer.to_torch(buffer.observations[: buffer.size(), 0]))
        outputs = model.actor(features)
        return policy.inferred.error(policy.inferred(features), outputs).mean().item()

    model.learn(50)
    early = error()
    model.learn(950, reset_num_timesteps=False)
    assert error() < 0.6 * early, (error(), early)
    name = "train/inference_action_error" if continuous else "train/inference_kl"
    logged = model.logger.name_to_value
    assert {name, f"{name}/speaker_0", f"{name}/listener_0", "train/inference_loss"} <= set(logged)
    assert logged[name] == pytest.approx(error(), rel=0.5)


def test_entropy_weight_keeps_the_gaussian_wider():
    def log_std_after(weight: float) -> float:
        model = MADDPG("MlpPolicy", SPREAD, infer_policies=True, inference_entropy_weight=weight, **FAST)
        model.learn(300)
        features = model.policy.features(model.replay_buffer.to_torch(model.replay_buffer.observations[:200, 0]))
        outputs = model.policy.inferred(features)
        return outputs[..., 5:].mean().item()

    assert log_std_after(10.0) > log_std_after(0.0)


def test_save_load_round_trip(tmp_path, continuous):
    env = gym.make(SPEAKER_LISTENER, continuous_actions=continuous)
    model = MADDPG("MlpPolicy", env, infer_policies=True, inference_entropy_weight=0.01, **FAST).learn(120)
    model.save(tmp_path / "model")
    loaded = MADDPG.load(tmp_path / "model", env=env)
    assert loaded.infer_policies and loaded.inference_entropy_weight == 0.01
    for name, tensor in model.policy.state_dict().items():
        assert th.equal(tensor, loaded.policy.state_dict()[name]), name
    saved_adam = model.policy.inferred.optimizer.state_dict()["state"][0]["exp_avg"]
    assert th.equal(loaded.policy.inferred.optimizer.state_dict()["state"][0]["exp_avg"], saved_adam)
    loaded.learn(60, reset_num_timesteps=False)


def test_iddpg_refuses_inferred_policies():
    with pytest.raises(ValueError, match="centralised critic"):
        IDDPG("MlpPolicy", SPREAD, infer_policies=True)


def test_inferred_policies_learn_cooperative_communication():
    """Seeded smoke run (about 20 s), discrete actions: the listener ends closer than untrained."""
    env = gym.make(SPEAKER_LISTENER, continuous_actions=False)
    model = MADDPG(
        "MlpPolicy", env, infer_policies=True, learning_starts=500, batch_size=128, buffer_size=20_000, seed=0
    )
    untrained = evaluate_agents(model, env, n_episodes=20, seed=1000).mean("target_distance_mean")
    model.learn(2000)
    trained = evaluate_agents(model, env, n_episodes=20, seed=1000).mean("target_distance_mean")
    assert trained < 0.6 * untrained, (trained, untrained)  # the untrained listener drifts off
