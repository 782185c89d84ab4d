"""Parameter sharing: one actor and one critic for all (homogeneous) agents, told apart by a one-hot id."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.evaluation import evaluate_agents

FAST = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0)
SHARED = dict(share_parameters=True)


def test_one_network_with_an_agent_id_input():
    policy = MADDPG("MlpPolicy", SPREAD, policy_kwargs=SHARED, **FAST).policy
    assert policy.actor.mu[0].weight.shape == (1, 18 + 3, 64)
    assert policy.critic.qf[0].weight.shape == (1, 3 * 18 + 3 + 3 * 5, 64)  # all observations, the id, all actions
    local = IDDPG("MlpPolicy", SPREAD, policy_kwargs=SHARED, **FAST).policy
    assert local.critic.qf[0].weight.shape == (1, 18 + 3 + 5, 64)


def test_agents_with_the_same_observation_act_apart_by_their_id():
    policy = MADDPG("MlpPolicy", SPREAD, policy_kwargs=SHARED, **FAST).policy
    obs = th.randn(1, 18).expand(3, 18)[None]  # every agent sees the same observation
    actions = policy._predict(obs)[0]
    assert not th.allclose(actions[0], actions[1]) and not th.allclose(actions[1], actions[2])
    # Agent i's action is the shared network on [o_i, one_hot(i)].
    manual = th.tanh(policy.actor.mu(th.cat([obs[0], th.eye(3)], dim=-1)[None]))[0]
    assert th.allclose(actions, manual, atol=1e-6)


def test_q_values_of_each_agent_use_its_id():
    policy = MADDPG("MlpPolicy", SPREAD, policy_kwargs=dict(**SHARED, critic_input="observations"), **FAST).policy
    features, actions = th.randn(4, 3, 18), th.rand(4, 3, 5)
    context = policy.critic.context(features, None)
    assert context.shape == (3, 4, 3 * 18 + 3)
    q = policy.critic(context, actions)
    manual = policy.critic.qf(th.cat([context, actions.flatten(1).expand(3, -1, -1)], dim=-1).flatten(0, 1)[None])
    assert q.shape == (1, 3, 4) and th.allclose(q[0], manual.view(3, 4), atol=1e-6)
    own = th.zeros(3, 4, 5, requires_grad=True)
    policy.critic(context, actions, own_actions=own)[0, 1].sum().backward()
    assert own.grad[1].abs().sum() > 0 and own.grad[[0, 2]].abs().sum() == 0


@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_heterogeneous_agents_are_refused(algo):
    with pytest.raises(ValueError, match="homogeneous agents.*speaker_0.*share_parameters=False"):
        algo("MlpPolicy", SPEAKER_LISTENER, policy_kwargs=SHARED)


@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_train_and_save_load(tmp_path, algo, continuous):
    env = gym.make(SPREAD, continuous_actions=continuous)
    model = algo("MlpPolicy", env, policy_kwargs=SHARED, **FAST).learn(120)
    before = model.actor.mu[0].weight.detach().clone()
    model.train(2, 32)
    assert not th.equal(model.actor.mu[0].weight, before)
    model.save(tmp_path / "m")
    loaded = algo.load(tmp_path / "m", env=env)
    assert loaded.policy.share_parameters and loaded.actor.mu[0].weight.shape[0] == 1
    obs = np.stack([env.reset(seed=s)[0] for s in range(3)])
    assert np.array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_sharing_combines_with_ensembles_and_inferred_policies():
    model = MADDPG("MlpPolicy", SPREAD, policy_kwargs=SHARED, n_sub_policies=2, infer_policies=True, **FAST)
    assert model.actor.mu[0].weight.shape[0] == 2  # one shared network per sub-policy
    model.learn(120)
    obs = gym.make(SPREAD).reset(seed=0)[0]
    assert model.predict(obs, sub_policies=1, deterministic=True)[0].shape == (3, 5)


def test_shared_parameters_learn_cooperative_navigation():
    """Seeded smoke run (about 20 s): the agents end closer to the landmarks than untrained."""
    env = gym.make(SPREAD)
    model = MADDPG(
        "MlpPolicy", env, policy_kwargs=SHARED, learning_starts=500, batch_size=128, buffer_size=20_000, seed=0
    )
    untrained = evaluate_agents(model, env, n_episodes=20, seed=1000).mean("landmark_distance_mean")
    model.learn(2500)
    trained = evaluate_agents(model, env, n_episodes=20, seed=1000).mean("landmark_distance_mean")
    assert trained < 0.9 * untrained, (trained, untrained)
