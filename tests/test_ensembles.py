"""Policy ensembles: K sub-policies per agent, one drawn per episode, each trained on its own transitions."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.common.ensembles import (
    as_sub_policy_indices,
    draw_sub_policies,
    select_sub_policies,
    sub_policy_mean,
    team_index,
)
from sb3_maddpg.common.evaluation import evaluate_agents

FAST = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0)


def test_k_times_n_actors_are_one_batched_network():
    model = MADDPG("MlpPolicy", SPREAD, n_sub_policies=4, **FAST)
    assert model.policy.actor.mu[0].weight.shape == (4 * 3, 18, 64)
    assert model.policy.critic.qf[0].weight.shape[0] == 3  # one critic per agent, shared by its sub-policies
    features = th.randn(7, 3, 18)
    all_outputs = model.actor.mu(features.transpose(0, 1).repeat(4, 1, 1)).view(4, 3, 7, 5)
    indices = th.randint(4, (7, 3))
    outputs = model.actor(features, indices)
    assert outputs.shape == (3, 7, 5)
    for b in range(7):
        for i in range(3):
            assert th.allclose(outputs[i, b], all_outputs[indices[b, i], i, b])


def test_default_model_is_unchanged():
    model = MADDPG("MlpPolicy", SPREAD, **FAST)
    assert model.policy.actor.mu[0].weight.shape[0] == 3 and "n_sub_policies" not in model.policy_kwargs
    assert model.replay_buffer.n_sub_policies == 1 and not hasattr(model.replay_buffer, "sub_policies")


def test_draws_share_the_index_within_a_team():
    np.random.seed(0)
    teams = team_index(("adversary", "agent", "adversary", "agent"))
    assert teams.tolist() == [0, 1, 0, 1]
    drawn = draw_sub_policies(500, 3, 4, teams)
    assert drawn.shape == (500, 4) and set(np.unique(drawn)) == {0, 1, 2}
    assert np.array_equal(drawn[:, 0], drawn[:, 2]) and np.array_equal(drawn[:, 1], drawn[:, 3])
    assert not np.array_equal(drawn[:, 0], drawn[:, 1])
    independent = draw_sub_policies(500, 3, 4)
    assert not np.array_equal(independent[:, 0], independent[:, 2])


def test_sub_policy_mean_averages_each_sub_policy_over_its_own_rows():
    values = th.tensor([[1.0, 2.0, 3.0, 10.0], [4.0, 4.0, 0.0, 0.0]])
    indices = th.tensor([[0, 1], [0, 1], [0, 0], [1, 0]])  # (B, N)
    # Agent 0: sub-policy 0 rows {0,1,2} mean 2, sub-policy 1 row {3} mean 10 -> 6.
    # Agent 1: sub-policy 1 rows {0,1} mean 4, sub-policy 0 rows {2,3} mean 0 -> 2.
    assert th.allclose(sub_policy_mean(values, indices, 2), th.tensor([6.0, 2.0]))
    # A sub-policy absent from the batch is left out, not counted as zero.
    assert th.allclose(sub_policy_mean(values, th.zeros(4, 2, dtype=th.long), 3), values.mean(1))
    assert th.allclose(sub_policy_mean(values, None, 1), values.mean(1))


def test_select_broadcasts_one_row_of_indices():
    outputs = th.arange(2 * 3 * 4 * 1.0).view(2, 3, 4, 1)
    chosen = select_sub_policies(outputs, th.tensor([[1, 0, 1]]))
    assert th.equal(chosen[0], outputs[1, 0]) and th.equal(chosen[1], outputs[0, 1])


def test_indices_are_validated():
    assert as_sub_policy_indices(2, 3, 3).tolist() == [[2, 2, 2]]
    assert as_sub_policy_indices([0, 1, 2], 3, 3).shape == (1, 3)
    with pytest.raises(ValueError, match=r"in \[0, 3\)"):
        as_sub_policy_indices([0, 1, 3], 3, 3)
    with pytest.raises(ValueError, match="one per agent"):
        as_sub_policy_indices([0, 1], 3, 3)
    with pytest.raises(ValueError, match="integers"):
        as_sub_policy_indices(0.5, 3, 3)


def test_buffer_keeps_one_index_per_episode_and_agent():
    model = MADDPG("MlpPolicy", SPREAD, n_sub_policies=3, **FAST).learn(250)  # 10 episodes of 25 steps
    stored = model.replay_buffer.sub_policies[:250, 0].reshape(10, 25, 3)
    assert np.all(stored == stored[:, :1])  # constant within each episode
    assert len({tuple(row) for row in stored[:, 0]}) > 1  # redrawn between episodes
    batch = model.replay_buffer.sample(16)
    assert batch.sub_policies.shape == (16, 3) and batch.sub_policies.dtype == th.long


def test_each_sub_policy_learns_only_from_its_own_rows():
    # Warm-up only, so the optimizer has no momentum yet: a member without gradient stays put.
    model = MADDPG("MlpPolicy", SPREAD, n_sub_policies=3, **{**FAST, "learning_starts": 200}).learn(100)
    buffer = model.replay_buffer
    buffer.sub_policies[: buffer.size()] = 1  # every stored transition acted with sub-policy 1
    before = model.actor.mu[0].weight.detach().clone().view(3, 3, 18, 64)
    model.train(gradient_steps=3, batch_size=32)
    after = model.actor.mu[0].weight.detach().view(3, 3, 18, 64)
    moved = (after - before).flatten(2).abs().sum(-1)  # (K, N), member k * N + i
    assert th.all(moved[1] > 0) and th.all(moved[[0, 2]] == 0)


def test_team_sharing_is_stored():
    model = MADDPG("MlpPolicy", "sb3_maddpg/SimpleTag-v0", n_sub_policies=3, sub_policy_per_team=True, **FAST)
    model.learn(200)
    teams = team_index(model.agent_spec.teams)
    stored = model.replay_buffer.sub_policies[:200, 0]
    for team in np.unique(teams):
        members = np.flatnonzero(teams == team)
        assert np.all(stored[:, members] == stored[:, members[:1]])


def test_predict_with_explicit_set_and_drawn_sub_policies():
    env = gym.make(SPREAD)
    model = MADDPG("MlpPolicy", env, n_sub_policies=3, **FAST)
    obs = np.stack([env.reset(seed=s)[0] for s in range(4)])
    per_k = [model.predict(obs, deterministic=True, sub_policies=k)[0] for k in range(3)]
    assert not np.allclose(per_k[0], per_k[1])
    mixed = model.predict(obs, deterministic=True, sub_policies=[0, 1, 2])[0]
    for i in range(3):
        assert np.allclose(mixed[:, i], per_k[i][:, i])
    model.set_sub_policies(2)
    assert np.allclose(model.predict(obs, deterministic=True)[0], per_k[2])
    model.set_sub_policies(None)  # drawn: kept across calls, redrawn where an episode starts
    first = model.predict(obs, deterministic=True)[0]
    assert np.allclose(model.predict(obs, deterministic=True)[0], first)
    drawn = model._drawn_sub_policies.copy()
    np.random.seed(3)
    model.predict(obs, episode_start=np.array([True, False, False, False]), deterministic=True)
    assert np.array_equal(model._drawn_sub_policies[1:], drawn[1:])


def test_evaluation_during_training_keeps_the_rollout_sub_policies():
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class ActedWithRolloutIndices(BaseCallback):
        """Runs after each step's action, before the EvalCallback of the same step."""

        def __init__(self) -> None:
            super().__init__()
            self.checked = 0

        def _on_step(self) -> bool:
            if self.num_timesteps > self.model.learning_starts:
                acted = self.model.policy.sub_policy_indices.cpu().numpy()
                assert np.array_equal(acted, self.model._rollout_sub_policies)
                self.checked += 1
            return True

    model = MADDPG("MlpPolicy", SPREAD, n_sub_policies=3, **FAST)
    eval_cb = EvalCallback(gym.make(SPREAD), eval_freq=10, n_eval_episodes=1)
    checker = ActedWithRolloutIndices()
    model.learn(150, callback=[checker, eval_cb])
    assert checker.checked == 100


@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_save_load_round_trip(tmp_path, algo, continuous):
    env = gym.make(SPEAKER_LISTENER, continuous_actions=continuous)
    model = algo("MlpPolicy", env, n_sub_policies=2, sub_policy_per_team=True, **FAST).learn(120)
    model.save(tmp_path / "model")
    loaded = algo.load(tmp_path / "model", env=env)
    assert loaded.n_sub_policies == 2 and loaded.sub_policy_per_team
    assert loaded.policy.actor.mu[0].weight.shape[0] == 4
    obs = np.stack([env.reset(seed=s)[0] for s in range(5)])
    for k in range(2):
        expected = model.predict(obs, deterministic=True, sub_policies=k)[0]
        assert np.array_equal(loaded.predict(obs, deterministic=True, sub_policies=k)[0], expected)
    loaded.learn(60, reset_num_timesteps=False)  # resumes with freshly drawn sub-policies


def test_errors():
    with pytest.raises(ValueError, match="positive integer"):
        MADDPG("MlpPolicy", SPREAD, n_sub_policies=0)
    with pytest.raises(ValueError, match="needs a policy ensemble"):
        MADDPG("MlpPolicy", SPREAD, **FAST).set_sub_policies(0)
    with pytest.raises(ValueError, match="set it on the algorithm"):
        MADDPG("MlpPolicy", SPREAD, policy_kwargs=dict(n_sub_policies=2), **FAST)
    from stable_baselines3.common.buffers import ReplayBuffer

    with pytest.raises(ValueError, match="MultiAgentReplayBuffer"):
        MADDPG("MlpPolicy", SPREAD, n_sub_policies=2, replay_buffer_class=ReplayBuffer, **FAST)


def test_ensemble_learns_cooperative_communication():
    """Seeded smoke run (about 20 s): the listener ends much closer to its target than untrained."""
    env = gym.make(SPEAKER_LISTENER)
    model = MADDPG("MlpPolicy", env, n_sub_policies=3, learning_starts=500, batch_size=128, buffer_size=20_000, seed=0)
    untrained = evaluate_agents(model, env, n_episodes=20, seed=1000).mean("target_distance_mean")
    model.learn(2000)
    trained = evaluate_agents(model, env, n_episodes=20, seed=1000).mean("target_distance_mean")
    assert trained < 0.85 * untrained, (trained, untrained)


def test_evaluation_draws_new_sub_policies_every_episode():
    env = gym.make(SPREAD, max_cycles=5)
    model = MADDPG("MlpPolicy", env, n_sub_policies=4, **FAST)
    drawn = []
    original = model._draw_sub_policies

    def spy(n_rows: int) -> np.ndarray:
        drawn.append(original(n_rows))
        return drawn[-1]

    model._draw_sub_policies = spy
    evaluate_agents(model, env, n_episodes=12, seed=0)
    assert len(drawn) == 12, "one draw per episode"
    assert len({d.tobytes() for d in drawn}) > 1, "the 12 draws were all the same"
