"""``team_critic=True``: one centralised critic for a team that shares its reward."""

import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.policies import CentralisedCritic

NO_UPDATES = dict(learning_starts=10_000, batch_size=64, buffer_size=2000, seed=0, policy_delay=2)


@pytest.mark.parametrize("n_critics", [1, 2])
def test_actor_pass_is_the_team_critic_with_each_agents_own_action(n_critics):
    """Row i of the actor pass is Q(x, a with agent i's slot replaced by own_actions[i]), value and gradient."""
    th.manual_seed(0)
    critic = CentralisedCritic(3, 5, 4, [16, 16], n_critics=n_critics, team=True)
    assert critic.qf[0].weight.shape[0] == n_critics  # one member per critic index, not per agent
    features, actions = th.randn(7, 3, 5), th.rand(7, 3, 4) * 2 - 1
    own = (th.rand(3, 7, 4) * 2 - 1).requires_grad_(True)
    context = critic.context(features, None)
    assert critic(context, actions).shape == (n_critics, 1, 7)
    q = critic(context, actions, own_actions=own)
    assert q.shape == (n_critics, 3, 7)
    (grad,) = th.autograd.grad(q.sum(), own)
    for i in range(3):
        replaced = actions.clone()
        replaced[:, i] = own[i].detach()
        replaced.requires_grad_(True)
        expected = critic(context, replaced)[:, 0]
        th.testing.assert_close(q[:, i], expected, rtol=1e-5, atol=1e-6)
        (expected_grad,) = th.autograd.grad(expected.sum(), replaced)
        th.testing.assert_close(grad[i], expected_grad[:, i], rtol=1e-5, atol=1e-6)
    th.testing.assert_close(critic.q1_forward(context, actions, own), q[0])
    assert all(p.grad is None for p in critic.parameters())


def _copy_team_into_every_agent(team: CentralisedCritic, per_agent: CentralisedCritic) -> None:
    n_agents = per_agent.n_agents
    with th.no_grad():
        for source, target in zip(team.parameters(), per_agent.parameters(), strict=True):
            target.copy_(source.repeat_interleave(n_agents, dim=0))  # member k * N + i <- team member k


def test_training_equals_the_papers_critics_started_equal():
    """With a shared reward, N per-agent critics that start equal stay equal, and the team critic
    computes them once: the same actors and critics after updates (to rounding)."""
    policy_kwargs = dict(net_arch=[32, 32], n_critics=2, simplex_actions=True)
    team = MADDPG("MlpPolicy", SPEAKER_LISTENER, policy_kwargs={**policy_kwargs, "team_critic": True}, **NO_UPDATES)
    per_agent = MADDPG("MlpPolicy", SPEAKER_LISTENER, policy_kwargs=policy_kwargs, **NO_UPDATES)
    team.learn(400)
    per_agent.learn(400)
    per_agent.replay_buffer = team.replay_buffer
    per_agent.actor.load_state_dict(team.actor.state_dict())
    per_agent.actor_target.load_state_dict(team.actor_target.state_dict())
    _copy_team_into_every_agent(team.critic, per_agent.critic)
    _copy_team_into_every_agent(team.critic_target, per_agent.critic_target)
    for model in (team, per_agent):  # the same batches (NumPy's global generator) and Gumbel samples (torch's)
        th.manual_seed(1)
        np.random.seed(1)
        model.train(gradient_steps=6, batch_size=64)
    for name, value in team.actor.state_dict().items():
        th.testing.assert_close(per_agent.actor.state_dict()[name], value, rtol=1e-4, atol=1e-5, msg=name)
    for team_param, agents_param in zip(team.critic.parameters(), per_agent.critic.parameters(), strict=True):
        th.testing.assert_close(agents_param, team_param.repeat_interleave(2, dim=0), rtol=1e-4, atol=1e-5)
    assert not th.equal(team.critic.qf[0].weight, team.critic_target.qf[0].weight)  # the updates happened


def test_rewards_that_differ_are_refused_at_the_first_update():
    model = MADDPG("MlpPolicy", SPREAD, learning_starts=50, batch_size=32, seed=0, policy_kwargs=dict(team_critic=True))
    with pytest.raises(ValueError, match=r"team_critic=True .* differ .* Use team_critic=False"):
        model.learn(100)
    assert model._n_updates == 1


@pytest.mark.parametrize(
    ("algo", "options", "message"),
    [
        (IDDPG, {}, "see only their own agent"),
        (MADDPG, {"critic_branch_size": 16}, "critic_branch_size"),
        (MADDPG, {"infer_policies": True}, "infer_policies"),
    ],
)
def test_team_critic_refuses_critics_that_are_not_one_centralised_mlp(algo, options, message):
    policy_kwargs = dict(team_critic=True, **{k: v for k, v in options.items() if k != "infer_policies"})
    algo_kwargs = {"infer_policies": True} if "infer_policies" in options else {}
    with pytest.raises(ValueError, match=message):
        algo("MlpPolicy", SPEAKER_LISTENER, policy_kwargs=policy_kwargs, **algo_kwargs, **NO_UPDATES)


def test_saved_and_loaded(tmp_path):
    model = MADDPG("MlpPolicy", SPEAKER_LISTENER, policy_kwargs=dict(team_critic=True), **NO_UPDATES)
    model.save(tmp_path / "team.zip")
    loaded = MADDPG.load(tmp_path / "team.zip")
    assert loaded.policy.team_critic and loaded.critic.n_value_rows == 1
    for name, value in model.policy.state_dict().items():
        assert th.equal(loaded.policy.state_dict()[name], value), name
