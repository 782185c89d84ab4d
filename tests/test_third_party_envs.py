"""PettingZoo envs this package did not write: SISL's pursuit and multiwalker, Butterfly's KAZ."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pymunk", reason="pettingzoo[sisl,butterfly] (the test extra)")
pytest.importorskip("Box2D", reason="pettingzoo[sisl] (the test extra)")

import supersuit as ss
from pettingzoo.butterfly import knights_archers_zombies_v11
from pettingzoo.sisl import multiwalker_v10, pursuit_v6
from pettingzoo.test import parallel_api_test

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.envs import JointEnv

#: A short run: the point is that every step and update goes through, not that it learns.
SHORT = dict(learning_starts=500, batch_size=32, buffer_size=3000, train_freq=50, gradient_steps=2, seed=0)


def ONE_TEAM(agent):  # KAZ's archers and knights fight the zombies together
    return "heroes"


def kaz(max_cycles=300):
    return knights_archers_zombies_v11.parallel_env(max_cycles=max_cycles)


def walkers(max_cycles=200):
    return multiwalker_v10.parallel_env(terminate_on_fall=False, max_cycles=max_cycles)


def episode_lengths(env, n_episodes=3, action=None):
    lengths = []
    for episode in range(n_episodes):
        env.reset(seed=episode)
        done, length = False, 0
        while not done:
            joint = np.zeros(env.action_space.shape, env.action_space.dtype) if action is None else action
            _, _, terminated, truncated, _ = env.step(joint)
            length, done = length + 1, terminated or truncated
        lengths.append(length)
    return lengths


def raw_lengths(make, n_episodes=3):
    lengths, env = [], make()
    for episode in range(n_episodes):
        env.reset(seed=episode)
        length = 0
        while env.agents:
            env.step({agent: np.zeros_like(env.action_space(agent).sample()) for agent in env.agents})
            length += 1
        lengths.append(length)
    return lengths


@pytest.mark.parametrize("make", [kaz, walkers], ids=["kaz", "multiwalker"])
def test_episodes_last_as_long_as_the_raw_envs(make):
    native = episode_lengths(JointEnv(make(), use_state=False, alive_flags=True, teams=ONE_TEAM))
    assert native == raw_lengths(make)
    # SuperSuit's black_death keeps the agents in, zero-filled; it reports the end one step after the
    # env's agent list empties (its last step has no agent left), otherwise the same episodes.
    padded = episode_lengths(JointEnv(ss.black_death_v3(make()), use_state=False, teams=ONE_TEAM))
    assert [length - 1 for length in padded] == native


def test_kaz_agents_die_and_training_goes_on():
    env = JointEnv(kaz(), use_state=False, alive_flags=True, reward_team="archer")
    model = MADDPG("MlpPolicy", env, **SHORT).learn(2000)
    alive = model.replay_buffer.agent_alive
    assert alive is not None and not alive[: model.replay_buffer.pos].all()


def test_multiwalker_falls_without_state():
    with pytest.raises(RuntimeError, match=r"state\(\) failed.*use_state=False"):
        episode_lengths(JointEnv(walkers()), n_episodes=1)
    model = MADDPG("MlpPolicy", JointEnv(walkers(), use_state=False, alive_flags=True), **SHORT).learn(2000)
    assert model.replay_buffer.agent_alive is not None


def test_pursuit_trains():
    env = pursuit_v6.parallel_env(max_cycles=100, n_pursuers=4, n_evaders=10)
    model = IDDPG("MlpPolicy", env, **SHORT).learn(2000)
    assert model.agent_spec.n_agents == 4 and model.agent_spec.obs_dims == (147,) * 4


@pytest.mark.parametrize("make", [kaz, walkers, lambda: pursuit_v6.parallel_env(max_cycles=50)])
def test_the_inner_env_passes_pettingzoos_parallel_api_test(make):
    joint = JointEnv(make(), use_state=False)
    parallel_api_test(joint.par_env, num_cycles=50)
