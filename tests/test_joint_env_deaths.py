"""Agents that finish early, competing teams and the right env object (JointEnv and the algorithms)."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from hypothesis import given, settings
from hypothesis import strategies as st
from pettingzoo.utils.conversions import aec_to_parallel, parallel_to_aec
from pettingzoo.utils.env import ParallelEnv

from sb3_maddpg import MADDPG
from sb3_maddpg.common.env_wrapping import check_single_agent_algorithm
from sb3_maddpg.common.finished_agents import as_mean_weights, masked_mean
from sb3_maddpg.envs import JointEnv

FAST = dict(learning_starts=20, batch_size=16, buffer_size=500, seed=0)


class DyingEnv(ParallelEnv):
    """Three agents; agent ``i`` terminates at step ``death_steps[i]`` (``None``: the time limit ``horizon``).

    Each agent's reward is 1 per step it plays, so its return is its number of steps. A finished agent
    leaves ``agents`` after the step it ends in, as PettingZoo envs do.
    """

    metadata = {"name": "dying", "render_modes": []}

    def __init__(self, death_steps=(2, 4, None), horizon=6, team_names=("a", "a", "a")):
        self.possible_agents = [f"{team}_{i}" for i, team in enumerate(team_names)]
        self.death_steps, self.horizon = dict(zip(self.possible_agents, death_steps, strict=True)), horizon
        self.seen_actions: list[set[str]] = []

    def observation_space(self, agent):
        return spaces.Box(-10, 10, (2,), np.float32)

    def action_space(self, agent):
        return spaces.Box(-1, 1, (1,), np.float32)

    def _obs(self, agent):
        return np.full(2, 1.0 + self.possible_agents.index(agent), np.float32)

    def reset(self, seed=None, options=None):
        self.agents, self.t = list(self.possible_agents), 0
        return {a: self._obs(a) for a in self.agents}, {a: {} for a in self.agents}

    def step(self, actions):
        self.seen_actions.append(set(actions))
        self.t += 1
        agents = self.agents
        terms = {a: self.death_steps[a] == self.t for a in agents}
        truncs = {a: self.t >= self.horizon and not terms[a] for a in agents}
        result = ({a: self._obs(a) for a in agents}, dict.fromkeys(agents, 1.0), terms, truncs, {a: {} for a in agents})
        self.agents = [a for a in agents if not (terms[a] or truncs[a])]
        return result


def run_episode(env, seed=0):
    env.reset(seed=seed)
    infos, rewards, done = [], [], False
    while not done:
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        infos.append((obs, info))
        rewards.append(reward)
        done = terminated or truncated
    return infos, rewards, terminated, truncated


def test_episode_lasts_as_long_as_the_raw_env():
    with pytest.warns(UserWarning, match="alive_flags=True"):
        infos, rewards, terminated, truncated = run_episode(JointEnv(DyingEnv()))
    assert len(infos) == 6 and truncated and not terminated  # agent 2 runs to the time limit
    assert "agent_alive" not in infos[0][1]  # while every agent plays, as in the batched envs
    alive = np.array([info.get("agent_alive", [True] * 3) for _, info in infos])
    # An agent is alive in the step it terminates in, and not from the next one on.
    np.testing.assert_array_equal(alive[:, 0], [1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(alive[:, 1], [1, 1, 1, 1, 0, 0])
    np.testing.assert_array_equal(alive[:, 2], [1, 1, 1, 1, 1, 1])
    last = infos[-1][1]
    np.testing.assert_array_equal(last["agent_episode_returns"], [2, 4, 6])
    np.testing.assert_array_equal(last["agent_terminations"], [True, True, False])
    np.testing.assert_array_equal(last["agent_truncations"], [False, False, True])
    # A finished agent's row is zeros once the env stops returning it; the scalar is the mean over all.
    np.testing.assert_array_equal(infos[3][0][0], [0, 0])
    np.testing.assert_array_equal(infos[3][0][1], [2, 2])
    assert rewards == pytest.approx([1, 1, 2 / 3, 2 / 3, 1 / 3, 1 / 3])


def test_finished_agents_get_no_action():
    raw = DyingEnv()
    env = JointEnv(raw, alive_flags=True)
    run_episode(env)
    assert raw.seen_actions[2] == {"a_1", "a_2"} and raw.seen_actions[5] == {"a_2"}


def test_every_agent_terminating_terminates_the_episode():
    _, _, terminated, truncated = run_episode(JointEnv(DyingEnv(death_steps=(2, 3, 5)), alive_flags=True))
    assert terminated and not truncated


@settings(max_examples=20, deadline=None)
@given(st.lists(st.integers(1, 8), min_size=3, max_size=3))
def test_episode_length_is_the_last_death(death_steps):
    env = JointEnv(DyingEnv(death_steps=tuple(death_steps), horizon=10), alive_flags=True)
    infos, _, terminated, _ = run_episode(env)
    assert len(infos) == max(death_steps) and terminated
    np.testing.assert_array_equal(infos[-1][1]["agent_episode_returns"], death_steps)


def test_agent_vanishing_without_flags_and_agents_coming_back_are_refused():
    class Vanishing(DyingEnv):
        def step(self, actions):
            result = super().step(actions)
            if self.t == 2:
                return tuple({k: v for k, v in d.items() if k != "a_2"} for d in result)
            return result

    env = JointEnv(Vanishing(), alive_flags=True)
    env.reset(seed=0)
    env.step(env.action_space.sample())
    with pytest.raises(RuntimeError, match=r"missing \['a_2'\].*without a termination"):
        env.step(env.action_space.sample())

    class Returning(DyingEnv):
        def step(self, actions):
            obs, rew, terms, truncs, infos = super().step(actions)
            if self.t == 4:  # a_0 died at step 2 and reappears as a live agent
                obs["a_0"], rew["a_0"], infos["a_0"] = self._obs("a_0"), 0.0, {}
                terms["a_0"] = truncs["a_0"] = False
            return obs, rew, terms, truncs, infos

    env = JointEnv(Returning(), alive_flags=True)
    env.reset(seed=0)
    with pytest.raises(RuntimeError, match="'a_0' is back in the env.*cannot add agents"):
        for _ in range(4):
            env.step(env.action_space.sample())


def test_buffer_keeps_the_alive_mask_and_losses_skip_finished_rows():
    model = MADDPG("MlpPolicy", JointEnv(DyingEnv(), alive_flags=True), **FAST).learn(60)
    buffer = model.replay_buffer
    assert buffer.agent_alive.dtype == bool and buffer.agent_alive.shape == (500, 1, 3)
    # 10 episodes of 6 steps: agent 0 plays 2 of each 6, agent 1 plays 4, agent 2 all.
    np.testing.assert_allclose(buffer.agent_alive[:60, 0].mean(axis=0), [2 / 6, 4 / 6, 1])
    # Its own last transition (a termination) has done=1: no bootstrap past its end.
    first_episode = buffer.agent_dones[:6, 0]
    np.testing.assert_array_equal(first_episode[:, 0], [0, 1, 1, 1, 1, 1])
    # The critics' input has one alive flag per agent.
    assert model.critic.alive_flags and model.policy.critic.qf[0].weight.shape[1] == 3 * 2 + 3 + 3 * 1


def test_no_deaths_keep_no_mask():
    model = MADDPG("MlpPolicy", JointEnv(DyingEnv(death_steps=(None,) * 3)), **FAST).learn(40)
    assert model.replay_buffer.agent_alive is None
    assert model.replay_buffer.sample(8).agent_alive is None


def test_masked_loss_rows_are_left_out():
    losses = th.tensor([[1.0, 100.0, 3.0], [2.0, 4.0, 6.0]])
    weights = th.tensor([[1.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
    assert masked_mean(losses, weights).tolist() == [2.0, 4.0]
    assert (losses * as_mean_weights(weights)).mean(dim=-1).tolist() == [2.0, 4.0]
    assert th.equal(masked_mean(losses, None), losses.mean(dim=-1))


def test_a_dead_agents_rows_stay_out_of_its_actor_loss():
    from stable_baselines3.common.logger import configure

    model = MADDPG("MlpPolicy", JointEnv(DyingEnv(), alive_flags=True), **FAST).learn(60)
    model.set_logger(configure(None, []))
    model.replay_buffer.agent_alive[:, :, 0] = False  # agent 0 dead in every row: no row of its loss counts
    model.train(gradient_steps=1, batch_size=64)
    losses = model.logger.name_to_value
    assert losses["train/actor_loss/a_0"] == 0.0 and losses["train/actor_loss/a_1"] != 0.0


# -- teams -----------------------------------------------------------------------------------------
def test_reward_team_makes_the_scalar_and_teams_report_returns():
    env = JointEnv(DyingEnv(death_steps=(None,) * 3, team_names=("prey", "hunter", "hunter")), reward_team="hunter")
    infos, rewards, _, _ = run_episode(env)
    assert rewards == [1.0] * 6
    last = infos[-1][1]
    assert last["team_episode_returns"] == {"prey": 6.0, "hunter": 6.0}
    assert last["team_return/hunter"] == 6.0
    with pytest.raises(ValueError, match=r"reward_team='wolf'.*teams are \['prey', 'hunter'\]"):
        JointEnv(DyingEnv(team_names=("prey", "hunter", "hunter")), reward_team="wolf")


def test_mixed_teams_warn_once():
    class TwoTeams(DyingEnv):
        metadata = {"name": "two_teams_warned_once", "render_modes": []}

    with pytest.warns(UserWarning, match=r"two_teams_warned_once has several teams \['prey', 'hunter'\].*reward_team="):
        JointEnv(TwoTeams(team_names=("prey", "hunter", "hunter")))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        JointEnv(TwoTeams(team_names=("prey", "hunter", "hunter")))
        JointEnv(TwoTeams(team_names=("prey", "hunter", "hunter")), reward_team="prey")


# -- the right object --------------------------------------------------------------------------------
def test_parallel_and_aec_envs_are_wrapped_by_the_algorithm():
    model = MADDPG("MlpPolicy", DyingEnv(death_steps=(None,) * 3), **FAST)
    assert isinstance(model.env.envs[0].unwrapped, JointEnv)
    aec = parallel_to_aec(DyingEnv(death_steps=(None,) * 3))
    model = MADDPG("MlpPolicy", aec, **FAST)
    assert model.agent_spec.n_agents == 3
    assert isinstance(aec_to_parallel(aec), ParallelEnv)


def test_jointenv_refuses_an_aec_env():
    with pytest.raises(TypeError, match="AEC env.*aec_to_parallel"):
        JointEnv(parallel_to_aec(DyingEnv()))


class StatefulEnv(DyingEnv):
    state_space = spaces.Box(-1, 1, (4,), np.float32)

    def state(self):
        if self.t >= 2:
            raise AttributeError("'NoneType' object has no attribute 'position'")
        return np.zeros(4, np.float32)


def test_failing_state_names_the_env_and_the_option():
    env = JointEnv(StatefulEnv(death_steps=(None,) * 3))
    env.reset(seed=0)
    env.step(env.action_space.sample())
    with pytest.raises(RuntimeError, match=r"dying.state\(\) failed.*use_state=False"):
        env.step(env.action_space.sample())
    env = JointEnv(StatefulEnv(death_steps=(None,) * 3), use_state=False)
    assert env.agent_spec.state_dim is None
    run_episode(env)
    with pytest.raises(ValueError, match="use_state=True.*no Box state_space"):
        JointEnv(DyingEnv(), use_state=True)


def test_single_agent_algorithm_on_a_joint_env_is_refused():
    env = gym.make("sb3_maddpg/SimpleSpread-v0")
    with pytest.raises(ValueError, match="TD3 is a single-agent algorithm.*MADDPG, IDDPG or MATD3"):
        check_single_agent_algorithm("TD3", env)
    check_single_agent_algorithm("matd3", env)
    check_single_agent_algorithm("TD3", gym.make("Pendulum-v1"))


# -- the CLI -----------------------------------------------------------------------------------------
def test_gym_packages_are_imported_for_record_video(tmp_path, monkeypatch):
    from sb3_maddpg.zoo.gym_packages import import_gym_packages

    (tmp_path / "my_envs_for_the_cli.py").write_text("import gymnasium\nIMPORTED = True\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    argv = ["--env", "my/X-v0", "--gym-packages", "my_envs_for_the_cli", "-n", "10"]
    assert import_gym_packages("record_video", list(argv)) == ["--env", "my/X-v0", "-n", "10"]
    import sys

    assert sys.modules["my_envs_for_the_cli"].IMPORTED
    assert import_gym_packages("train", list(argv)) == argv  # rl-zoo3's train parses it itself
    with pytest.raises(SystemExit, match="--gym-packages no_such_module_here: cannot import"):
        import_gym_packages("plot_train", ["--gym-packages", "no_such_module_here"])


def test_state_is_asked_for_only_when_a_critic_reads_it():
    from sb3_maddpg import IDDPG

    class CountingState(StatefulEnv):
        calls = 0

        def state(self):
            CountingState.calls += 1
            return np.zeros(4, np.float32)

    model = IDDPG("MlpPolicy", JointEnv(CountingState(death_steps=(None,) * 3)), **FAST)
    CountingState.calls = 0
    model.learn(30)
    assert CountingState.calls == 0 and model.replay_buffer.state_dim is None
    MADDPG("MlpPolicy", JointEnv(CountingState(death_steps=(None,) * 3)), **FAST).learn(30)
    assert CountingState.calls > 30  # MADDPG's critics read it (critic_input="auto")


def test_td3_on_a_joint_env_is_refused_by_the_cli(tmp_path, monkeypatch):
    pytest.importorskip("rl_zoo3")
    from sb3_maddpg.zoo.cli import main

    monkeypatch.chdir(tmp_path)
    argv = ["train", "--algo", "td3", "--env", "sb3_maddpg/SimpleSpread-v0", "-n", "200", "-f", str(tmp_path)]
    with pytest.raises(ValueError, match="td3 is a single-agent algorithm.*MADDPG, IDDPG or MATD3"):
        main([*argv, "-params", "learning_starts:100"])


def test_team_returns_reach_monitor_files_and_evaluate_agents(tmp_path):
    from stable_baselines3.common.monitor import Monitor, load_results

    from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents

    def make():
        return JointEnv(DyingEnv(death_steps=(None,) * 3, team_names=("prey", "hunter", "hunter")), reward_team="prey")

    env = Monitor(make(), str(tmp_path / "run"), info_keywords=("team_return/prey", "team_return/hunter"))
    run_episode(env)
    env.close()
    row = load_results(str(tmp_path)).iloc[0]
    assert row["team_return/prey"] == 6.0 and row["team_return/hunter"] == 6.0 and row["r"] == 6.0
    summary = evaluate_agents(RandomPolicy(make().action_space, seed=0), make(), n_episodes=2).summary()
    assert summary["return/prey"] == 6.0 and summary["return/hunter"] == 6.0


def test_the_competitive_ids_name_their_scalar_team():
    import yaml

    from sb3_maddpg.zoo.registration import hyperparams_file

    for algo in ("maddpg", "iddpg", "matd3"):
        entries = yaml.safe_load(hyperparams_file(algo).read_text())
        for env_id, team in [("SimplePush", "agent"), ("SimpleAdversary", "agent"), ("SimpleTag", "adversary")]:
            assert entries[f"sb3_maddpg/{env_id}-v0"]["env_kwargs"] == {"reward_team": team}
            env = gym.make(f"sb3_maddpg/{env_id}-v0", reward_team=team)
            assert team in env.unwrapped.agent_spec.teams
        assert entries["sb3_maddpg/SimpleCrypto-v0"]["env_kwargs"] == {"reward_team": "bob"}
        assert "env_kwargs" not in entries["sb3_maddpg/SimpleSpread-v0"]  # the anchor's own stay its own


@pytest.mark.parametrize(
    "options",
    [
        {"infer_policies": True},
        {"n_sub_policies": 2},
        {"policy_kwargs": {"n_critics": 2, "share_parameters": True}},
        {"policy_kwargs": {"critic_branch_size": 16}},
    ],
    ids=["inferred", "ensemble", "shared_twin", "branched"],
)
def test_deaths_train_with_the_policy_options(options):
    model = MADDPG("MlpPolicy", JointEnv(DyingEnv(), alive_flags=True), **FAST, **options).learn(60)
    assert model.replay_buffer.agent_alive is not None
    assert all(th.isfinite(p).all() for p in model.policy.parameters())


def test_a_dead_agents_rows_stay_out_of_its_critic_loss():
    """Rewards written into agent 0's rows after its death change nothing of its critic's loss."""
    from stable_baselines3.common.logger import configure

    def critic_loss_after_an_update(poison: float) -> float:
        model = MADDPG("MlpPolicy", JointEnv(DyingEnv(), alive_flags=True), **FAST).learn(60)
        model.set_logger(configure(None, []))
        buffer = model.replay_buffer
        buffer.agent_rewards[:60, 0, 0][~buffer.agent_alive[:60, 0, 0]] = poison
        np.random.seed(1)
        model.train(gradient_steps=1, batch_size=64)
        return model.logger.name_to_value["train/critic_loss/a_0"]

    assert critic_loss_after_an_update(1e6) == critic_loss_after_an_update(0.0)


@pytest.mark.parametrize("algorithm", ["IDDPG", "MATD3"])
def test_deaths_train_with_iddpg_and_matd3(algorithm):
    import sb3_maddpg

    model = getattr(sb3_maddpg, algorithm)("MlpPolicy", JointEnv(DyingEnv(), alive_flags=True), **FAST).learn(60)
    assert model.replay_buffer.agent_alive is not None


def test_the_alive_mask_is_saved_with_the_buffer_and_old_buffers_still_fill(tmp_path):
    model = MADDPG("MlpPolicy", JointEnv(DyingEnv(), alive_flags=True), **FAST).learn(60)
    model.save_replay_buffer(tmp_path / "buffer")
    saved = model.replay_buffer.agent_alive.copy()
    model.load_replay_buffer(tmp_path / "buffer")
    np.testing.assert_array_equal(model.replay_buffer.agent_alive, saved)
    del model.replay_buffer.agent_alive  # as a buffer saved before the mask existed
    model.learn(30, reset_num_timesteps=False)
    assert model.replay_buffer.agent_alive is not None
