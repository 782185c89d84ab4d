"""TD3's remedies for overestimation in MADDPG and IDDPG: twin critics, target smoothing, policy delay."""

import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD
from stable_baselines3.common.logger import configure

from sb3_maddpg import IDDPG, MADDPG

FAST = dict(learning_starts=64, batch_size=32, buffer_size=2000, seed=0)
TWIN = dict(policy_kwargs=dict(n_critics=2))


def _fixed_batch(model):
    """Every later ``sample`` returns the same batch, so the update can be recomputed by hand."""
    batch = model.replay_buffer.sample(32)
    model.replay_buffer.sample = lambda *args, **kwargs: batch
    model.set_logger(configure(None, []))
    return batch


def _changed(before, module):
    return any(not th.equal(old, new) for old, new in zip(before, module.parameters(), strict=True))


@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_twin_critics_train_towards_the_smaller_target(algo):
    model = algo("MlpPolicy", SPREAD, **TWIN, **FAST).learn(100)
    policy = model.policy
    assert policy.critic.qf[0].weight.shape[0] == 2 * 3  # member k * N + i: critic k of agent i
    with th.no_grad():  # the second target critics value everything 5 lower than the first
        policy.critic_target.qf[-1].bias[3:] = policy.critic_target.qf[-1].bias[:3] - 5.0
        policy.critic_target.qf[-1].weight[3:] = policy.critic_target.qf[-1].weight[:3]
        for layer in (0, 2):
            policy.critic_target.qf[layer].weight[3:] = policy.critic_target.qf[layer].weight[:3]
            policy.critic_target.qf[layer].bias[3:] = policy.critic_target.qf[layer].bias[:3]
    data = _fixed_batch(model)
    with th.no_grad():
        next_actions = policy.differentiable_actions(model.actor_target(data.next_observations), 1.0, "soft").transpose(
            0, 1
        )
        next_context = policy.critic.context(data.next_observations, data.next_states)
        next_q = model.critic_target(next_context, next_actions)
        assert th.allclose(next_q[1], next_q[0] - 5.0, atol=1e-4)
        context = policy.critic.context(data.observations, data.states)
        q = model.critic(context, policy.buffer_actions(data.actions))
        target = data.agent_rewards.T + (1 - data.agent_dones.T) * model.gamma * next_q[1]
        expected = (q - target).pow(2).mean(dim=2).mean().item()
        with_first = (q - (target + 5.0 * model.gamma * (1 - data.agent_dones.T))).pow(2).mean(dim=2).mean().item()
    model.train(1, 32)
    logged = model.logger.name_to_value["train/critic_loss"]
    assert logged == pytest.approx(expected, rel=1e-4) and abs(expected - with_first) > 1.0


def test_policy_delay_updates_actors_and_targets_every_other_step():
    model = MADDPG("MlpPolicy", SPREAD, policy_delay=2, **FAST).learn(100)
    _fixed_batch(model)
    steps = model._n_updates
    actor_before = [p.clone() for p in model.actor.parameters()]
    target_before = [p.clone() for p in model.critic_target.parameters()]
    model.train(1, 32)  # an update whose count is odd or even: exactly one of two consecutive moves the actor
    assert _changed(actor_before, model.actor) == ((steps + 1) % 2 == 0) == _changed(target_before, model.critic_target)
    model.train(4, 32)
    actor_steps = model.actor.optimizer.state[next(model.actor.parameters())]["step"].item()
    critic_steps = model.critic.optimizer.state[next(model.critic.parameters())]["step"].item()
    assert actor_steps == critic_steps // 2 and critic_steps == model._n_updates


def test_target_policy_noise_is_clipped_and_only_changes_the_critic_target():
    def critic_after_update(**options):
        model = MADDPG("MlpPolicy", SPREAD, **FAST, **options).learn(100)
        _fixed_batch(model)
        th.manual_seed(1)
        model.train(1, 32)
        return th.cat([p.flatten() for p in model.critic.parameters()])

    plain = critic_after_update()
    assert th.equal(plain, critic_after_update(target_policy_noise=0.5, target_noise_clip=0.0))
    assert not th.allclose(plain, critic_after_update(target_policy_noise=0.5))


def test_twin_critic_model_saves_and_loads(tmp_path):
    model = IDDPG("MlpPolicy", SPEAKER_LISTENER, **TWIN, target_policy_noise=0.2, policy_delay=2, **FAST).learn(120)
    model.save(tmp_path / "twin")
    loaded = IDDPG.load(tmp_path / "twin")
    assert loaded.policy.n_critics == 2 and loaded.policy_delay == 2 and loaded.target_policy_noise == 0.2
    for saved, restored in zip(model.critic.parameters(), loaded.critic.parameters(), strict=True):
        assert th.equal(saved, restored)
    obs = np.random.default_rng(0).standard_normal((4, 2, 11)).astype(np.float32)
    assert np.array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (dict(policy_kwargs=dict(n_critics=0)), "n_critics must be a positive integer"),
        (dict(policy_delay=0), "policy_delay=0 is not valid: a positive integer"),
        (dict(target_policy_noise=-0.1), "target_policy_noise and target_noise_clip must be >= 0"),
    ],
)
def test_bad_td3_options_are_refused(options, message):
    with pytest.raises(ValueError, match=message):
        MADDPG("MlpPolicy", SPREAD, **options)


@pytest.mark.parametrize(
    "layout",
    [
        dict(policy_kwargs=dict(share_parameters=True)),
        dict(policy_kwargs=dict(net_arch=dict(pi=[32], qf=[16, 16]), critic_branch_size=8)),
        dict(infer_policies=True),
        dict(n_sub_policies=2),
    ],
    ids=["shared", "branched", "inferred", "ensemble"],
)
def test_twin_critics_in_every_critic_layout(layout):
    """Twin critics are independent networks in every layout: the actor pass uses the first, the
    target the smaller."""
    layout = {**layout, "policy_kwargs": {**layout.get("policy_kwargs", {}), "n_critics": 2}}
    model = MADDPG("MlpPolicy", SPREAD, **layout, **FAST).learn(100)
    policy = model.policy
    data = model.replay_buffer.sample(8)
    context = policy.critic.context(data.observations, data.states)
    q = model.critic(context, policy.buffer_actions(data.actions))
    assert q.shape == (2, 3, 8) and not th.allclose(q[0], q[1])
    own = th.zeros(3, 8, 5, requires_grad=True)
    q_own = model.critic(context, policy.buffer_actions(data.actions), own_actions=own)
    assert q_own.shape == (2, 3, 8)
    q_own[0, 1].sum().backward()
    assert own.grad[1].abs().sum() > 0 and own.grad[[0, 2]].abs().sum() == 0
