"""MADDPG and IDDPG as SB3 algorithms: building, batching, and the update itself."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.iddpg import IDDPGPolicy
from sb3_maddpg.maddpg import MADDPGPolicy

FAST = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0)


@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_learn_and_predict(algo, continuous):
    env = gym.make(SPEAKER_LISTENER, continuous_actions=continuous)
    model = algo("MlpPolicy", env, **FAST).learn(150)
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert action.shape == env.action_space.shape
    assert env.action_space.contains(action.astype(env.action_space.dtype))
    batch_action, _ = model.predict(np.stack([obs, obs]), deterministic=True)
    assert batch_action.shape == (2, *env.action_space.shape)


def test_string_env_id_and_policy_classes():
    model = MADDPG("MlpPolicy", SPREAD, **FAST)
    assert isinstance(model.policy, MADDPGPolicy) and model.agent_spec.n_agents == 3
    assert isinstance(IDDPG("MlpPolicy", SPREAD, **FAST).policy, IDDPGPolicy)


def test_one_module_holds_every_agent():
    model = MADDPG("MlpPolicy", SPREAD, **FAST)
    first = model.policy.actor.mu[0]
    assert first.weight.shape[0] == 3
    # Centralised critic: all observations (or the state) and all actions; IDDPG's: its own only.
    critic_in = model.policy.critic.qf[0].weight.shape[1]
    assert critic_in == 3 * 18 + 3 * 5
    local = IDDPG("MlpPolicy", SPREAD, **FAST).policy.critic.qf[0].weight.shape[1]
    assert local == 18 + 5


def test_training_mode_reaches_every_network_and_device_follows_the_buffers():
    policy = MADDPG("MlpPolicy", SPREAD, **FAST).policy
    policy.set_training_mode(False)
    policy.critic.train()  # changed behind the policy's back
    policy.set_training_mode(False)
    online = [*policy.actor.modules(), *policy.critic.modules()]
    assert not policy.training and not any(module.training for module in online)
    policy.set_training_mode(True)
    assert policy.training and all(module.training for module in online)
    assert policy.device == next(policy.parameters()).device == policy.act_mask.device


@pytest.mark.parametrize("actions", ["tanh", "simplex", "discrete"])
def test_rollout_actions_are_sb3s_predict_path_exactly(actions):
    """The rollout's direct action selection gives, bit for bit, the actions and buffer actions of
    SB3's ``_sample_action`` through ``predict``, noise and Gumbel draws included."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    env = gym.make(SPEAKER_LISTENER, continuous_actions=actions != "discrete")
    kwargs = dict(policy_kwargs=dict(simplex_actions=True)) if actions == "simplex" else {}
    model = MADDPG("MlpPolicy", env, **FAST, **kwargs).learn(80)
    draws = []
    for sample_action in (MADDPG._sample_action, OffPolicyAlgorithm._sample_action):
        np.random.seed(5)
        th.manual_seed(5)
        draws.append([sample_action(model, model.learning_starts, model.action_noise, 1) for _ in range(10)])
    for (action, buffer_action), (sb3_action, sb3_buffer_action) in zip(*draws, strict=True):
        assert np.array_equal(action, sb3_action) and np.array_equal(buffer_action, sb3_buffer_action)
    assert len({buffer_action.tobytes() for _, buffer_action in draws[0]}) > 1  # the draws differ step to step


def test_rollout_acts_with_the_training_envs_sub_policies():
    model = MADDPG("MlpPolicy", SPREAD, n_sub_policies=3, **FAST).learn(60)
    model._rollout_sub_policies = np.array([[2, 0, 1]])
    action, _ = model._sample_action(model.learning_starts, None, 1)
    expected, _ = model.predict(model._last_obs, sub_policies=[2, 0, 1])
    assert np.allclose(action, expected) and model._drawn_sub_policies is None


def test_padded_action_dims_are_masked():
    env = gym.make(SPEAKER_LISTENER, continuous_actions=True)
    model = MADDPG("MlpPolicy", env, **FAST)
    obs = th.as_tensor(env.reset(seed=0)[0])[None]
    speaker_action = model.policy._predict(obs)[0, 0]
    assert th.all(speaker_action[3:] == 0)  # the speaker has 3 action dims, padded to 5
    discrete = MADDPG("MlpPolicy", gym.make(SPEAKER_LISTENER, continuous_actions=False), **FAST)
    for _ in range(20):
        assert discrete.predict(obs.numpy()[0], deterministic=False)[0][0] < 3


def test_masking_is_skipped_only_without_padded_dims():
    spread, listener = (MADDPG("MlpPolicy", env_id, **FAST).policy for env_id in (SPREAD, SPEAKER_LISTENER))
    assert spread.actions_unpadded and not listener.actions_unpadded  # the speaker has 3 of 5 dims
    actions = th.randn(4, 3, 5)
    assert th.equal(spread.mask_actions(actions, spread.act_mask), actions * spread.act_mask)
    masked = listener.mask_actions(th.randn(4, 2, 5), listener.act_mask)
    assert (masked[:, 0, 3:] == 0).all() and (masked[:, 1] != 0).all()


def test_actor_update_sees_own_action_in_own_slot_only():
    model = MADDPG("MlpPolicy", SPREAD, policy_kwargs=dict(critic_input="observations"), **FAST)
    policy = model.policy
    obs = th.randn(4, 3, 18)
    actions = th.zeros(4, 3, 5)
    own = th.ones(3, 4, 5, requires_grad=True)
    context = policy.critic.context(obs, None)
    q = policy.critic(context, actions, own_actions=own)[0]
    q[1].sum().backward()
    # Critic 1's value depends on agent 1's own action only, not on the others' policy actions.
    assert own.grad[1].abs().sum() > 0 and own.grad[[0, 2]].abs().sum() == 0


@pytest.mark.parametrize("n_critics", [1, 2])
@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_split_first_layer_matches_the_plain_critic(algo, n_critics):
    """The actor update's critic pass (first layer split at the own action) equals the critic on the
    concatenated input, in value and in the gradient to the own actions, and leaves the critic's
    weights without gradients; with twin critics, member k * N + i is critic k of agent i."""
    policy = algo("MlpPolicy", SPREAD, policy_kwargs=dict(n_critics=n_critics), **FAST).policy
    obs, actions = th.randn(7, 3, 18), th.rand(7, 3, 5) * 2 - 1
    own = (th.rand(3, 7, 5) * 2 - 1).requires_grad_(True)
    context = policy.critic.context(obs, None)
    fast = policy.critic(context, actions, own_actions=own)
    (fast_grad,) = th.autograd.grad(fast.sum(), own)
    if policy.centralised_critic:
        joint = actions.unsqueeze(0).repeat(3, 1, 1, 1)
        joint[th.arange(3), :, th.arange(3)] = own
        inputs = th.cat([context, joint.flatten(2)], dim=-1)
    else:
        inputs = th.cat([context, own], dim=-1)
    plain = policy.critic.qf(inputs.repeat(n_critics, 1, 1)).view(n_critics, 3, 7)
    (plain_grad,) = th.autograd.grad(plain.sum(), own)
    assert fast.shape == (n_critics, 3, 7)
    assert th.allclose(fast, plain, atol=1e-5) and th.allclose(fast_grad, plain_grad, atol=1e-5)
    assert all(p.grad is None for p in policy.critic.parameters())
    assert all(p.requires_grad for p in policy.critic.parameters())


@pytest.mark.parametrize(
    "policy_kwargs",
    [dict(n_critics=2), dict(n_critics=3), dict(n_critics=2, share_parameters=True), dict(n_critics=1)],
    ids=["twin", "three", "shared_twin", "single"],
)
@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_q1_forward_is_the_first_critic_of_the_actor_pass(algo, policy_kwargs):
    """The actor update's Q-values (SB3's q1_forward) equal the first critic of the full actor pass,
    value and gradient bit for bit, and evaluate no other critic."""
    policy = algo("MlpPolicy", SPREAD, policy_kwargs=policy_kwargs, **FAST).policy
    obs, actions = th.randn(7, 3, 18), th.rand(7, 3, 5) * 2 - 1
    own = (th.rand(3, 7, 5) * 2 - 1).requires_grad_(True)
    context = policy.critic.context(obs, None)
    full = policy.critic(context, actions, own_actions=own)
    (full_grad,) = th.autograd.grad(full[0].sum(), own)
    first = policy.critic.q1_forward(context, actions, own)
    (first_grad,) = th.autograd.grad(first.sum(), own)
    assert first.shape == (3, 7)
    assert th.equal(first, full[0]) and th.equal(first_grad, full_grad)
    assert all(p.grad is None for p in policy.critic.parameters())
    if policy.critic.split_first_layer and policy_kwargs["n_critics"] > 1:
        with th.no_grad():  # NaN in the other critics reaches the gradient (0 * NaN) if they are evaluated
            for layer in list(policy.critic.qf)[::2]:
                layer.weight[3:] = float("nan")
        again = policy.critic.q1_forward(context, actions, own)
        assert th.equal(again, first) and th.equal(th.autograd.grad(again.sum(), own)[0], first_grad)


def test_train_changes_every_agents_networks_and_tracks_targets():
    model = MADDPG("MlpPolicy", SPREAD, **FAST).learn(100)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.train(gradient_steps=5, batch_size=32)
    after = model.policy.state_dict()
    for name in ("actor.mu.0.weight", "critic.qf.0.weight", "actor_target.mu.0.weight", "critic_target.qf.0.weight"):
        changed = (after[name] - before[name]).flatten(1).abs().sum(1)
        assert th.all(changed > 0), name  # every agent's slice moved
    # Polyak: the target moved by about tau of the gap.
    gap = before["actor.mu.0.weight"] - before["actor_target.mu.0.weight"]
    moved = after["actor_target.mu.0.weight"] - before["actor_target.mu.0.weight"]
    assert moved.abs().sum() < gap.abs().sum()


def test_temperature_schedule_is_applied_logged_and_saved(tmp_path):
    env = gym.make(SPEAKER_LISTENER, continuous_actions=False)
    model = MADDPG("MlpPolicy", env, gumbel_temperature="lin_1.0_0.5", gumbel_estimator="straight_through", **FAST)
    assert model.temperature == 1.0
    model.learn(200)
    assert model.temperature == pytest.approx(0.5, abs=0.01)
    model.save(tmp_path / "m")
    loaded = MADDPG.load(tmp_path / "m")
    assert loaded.gumbel_temperature == "lin_1.0_0.5" and loaded.temperature_schedule(0.0) == pytest.approx(0.5)


def test_ou_noise_and_explicit_noise():
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    model = MADDPG("MlpPolicy", SPREAD, noise_type="ornstein-uhlenbeck", exploration_noise=0.3, **FAST)
    assert isinstance(model.action_noise, OrnsteinUhlenbeckActionNoise) and model.action_noise().shape == (3, 5)
    noise = NormalActionNoise(np.zeros((3, 5)), np.full((3, 5), 0.2))
    assert MADDPG("MlpPolicy", SPREAD, action_noise=noise, **FAST).action_noise is noise


def test_heterogeneous_net_arch_and_branched_critic():
    model = MADDPG(
        "MlpPolicy", SPREAD, policy_kwargs=dict(net_arch=dict(pi=[32], qf=[16, 16]), critic_branch_size=8), **FAST
    )
    assert model.policy.actor.mu[0].weight.shape == (3, 18, 32)
    model.learn(80)


def test_seeded_runs_are_identical():
    def run():
        model = MADDPG("MlpPolicy", SPREAD, **FAST).learn(120)
        return th.cat([p.flatten() for p in model.policy.parameters()])

    assert th.equal(run(), run())
