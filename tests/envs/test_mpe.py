"""The MADDPG paper's MPE scenarios (sb3_maddpg.envs.mpe): API, spaces, episode length, metrics."""

from __future__ import annotations

import importlib
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_maddpg.envs  # noqa: F401  (registers the ids)
from sb3_maddpg.envs.mpe import MODULES
from sb3_maddpg.envs.mpe.metrics import (
    closest_distance,
    contacts_between,
    count_collisions_within,
    count_contacts_between,
    coverage_distance,
    covered_landmarks,
    decoded_correctly,
    pairwise_distances,
    squared_error,
)

# module -> (gymnasium id, mpe2 module, {agent: (obs dim, number of actions)})
SCENARIOS = {
    "simple_speaker_listener_v0": (
        "SimpleSpeakerListener-v0",
        "simple_speaker_listener_v4",
        {"speaker_0": (3, 3), "listener_0": (11, 5)},
    ),
    "simple_spread_v0": ("SimpleSpread-v0", "simple_spread_v3", {f"agent_{i}": (18, 5) for i in range(3)}),
    "simple_push_v0": ("SimplePush-v0", "simple_push_v3", {"adversary_0": (8, 5), "agent_0": (19, 5)}),
    "simple_adversary_v0": (
        "SimpleAdversary-v0",
        "simple_adversary_v3",
        {"adversary_0": (8, 5), "agent_0": (10, 5), "agent_1": (10, 5)},
    ),
    "simple_tag_v0": (
        "SimpleTag-v0",
        "simple_tag_v3",
        {"adversary_0": (16, 5), "adversary_1": (16, 5), "adversary_2": (16, 5), "agent_0": (14, 5)},
    ),
    "simple_crypto_v0": ("SimpleCrypto-v0", "simple_crypto_v3", {"eve_0": (4, 4), "bob_0": (8, 4), "alice_0": (8, 4)}),
}
CASES = [(name, continuous) for name in SCENARIOS for continuous in (True, False)]
CASE_IDS = [f"{name}-{'box' if continuous else 'discrete'}" for name, continuous in CASES]


def load(name: str):
    return importlib.import_module(f"sb3_maddpg.envs.mpe.{name}")


def random_actions(env, rng: np.random.Generator) -> dict:
    actions = {}
    for agent in env.agents:
        space = env.action_space(agent)
        if isinstance(space, gymnasium.spaces.Discrete):
            actions[agent] = int(rng.integers(space.n))
        else:
            actions[agent] = rng.uniform(space.low, space.high).astype(space.dtype)
    return actions


def noop_actions(env) -> dict:
    return {
        agent: 0
        if isinstance(env.action_space(agent), gymnasium.spaces.Discrete)
        else np.zeros(env.action_space(agent).shape, np.float32)
        for agent in env.agents
    }


def steps(env, seed: int, episodes: int = 1):
    """Random-action steps: yields (actions, rewards, metrics) after each step, ``None`` at each reset."""
    rng = np.random.default_rng(seed)
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        yield None
        while env.agents:
            actions = random_actions(env, rng)
            _, rewards, _, _, infos = env.step(actions)
            yield actions, rewards, infos[next(iter(infos))]["metrics"]


def episode_steps(env, seed: int, episodes: int = 1):
    """As :func:`steps`, without the reset markers."""
    return (step for step in steps(env, seed, episodes) if step is not None)


def place(entity, xy) -> None:
    entity.state.p_pos = np.asarray(xy, dtype=np.float64)
    entity.state.p_vel = np.zeros(2)


def test_registry_lists_every_module():
    assert set(MODULES) == set(SCENARIOS)
    for name in MODULES:
        module = load(name)
        assert {"env", "raw_env", "parallel_env"} <= set(dir(module))


# -- API, spaces, episode length -------------------------------------------------------------
@pytest.mark.parametrize(("name", "continuous"), CASES, ids=CASE_IDS)
def test_pettingzoo_api_and_seed(name, continuous):
    module = load(name)
    parallel_api_test(module.parallel_env(continuous_actions=continuous), num_cycles=60)
    parallel_seed_test(lambda: module.parallel_env(continuous_actions=continuous), num_cycles=60)
    api_test(module.env(continuous_actions=continuous), num_cycles=30)


@pytest.mark.parametrize(("name", "continuous"), CASES, ids=CASE_IDS)
def test_spaces_as_documented(name, continuous):
    env = load(name).parallel_env(continuous_actions=continuous)
    expected = SCENARIOS[name][2]
    assert env.possible_agents == list(expected)
    assert env.metadata["name"] == name and env.metadata["render_modes"] == ["rgb_array", "human"]
    obs, infos = env.reset(seed=3)
    for agent, (obs_dim, n_actions) in expected.items():
        assert env.observation_space(agent) is env.observation_space(agent)
        assert env.observation_space(agent).shape == (obs_dim,)
        assert obs[agent].dtype == np.float32 and obs[agent].shape == (obs_dim,)
        space = env.action_space(agent)
        if continuous:
            assert isinstance(space, gymnasium.spaces.Box) and space.shape == (n_actions,)
            assert (space.low == 0).all() and (space.high == 1).all()
        else:
            assert isinstance(space, gymnasium.spaces.Discrete) and space.n == n_actions
        assert set(infos[agent]["metrics"]) == set(infos[env.possible_agents[0]]["metrics"])
    assert env.state().shape == (sum(d for d, _ in expected.values()),)
    # No state_space: the joint adapter must not announce a state that repeats the observations.
    assert not hasattr(env, "state_space")


@pytest.mark.parametrize(("name", "continuous"), CASES, ids=CASE_IDS)
def test_joint_env_checks(name, continuous):
    env_id = f"sb3_maddpg/{SCENARIOS[name][0]}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # infinite obs bounds, 2-D observations
        gym_check_env(gymnasium.make(env_id, continuous_actions=continuous).unwrapped)
        sb3_check_env(gymnasium.make(env_id, continuous_actions=continuous).unwrapped)
    env = gymnasium.make(env_id, continuous_actions=continuous)
    n_agents = len(SCENARIOS[name][2])
    space = env.action_space
    if continuous:
        assert isinstance(space, gymnasium.spaces.Box) and space.shape[0] == n_agents
    else:
        assert isinstance(space, gymnasium.spaces.MultiDiscrete)
        assert list(space.nvec) == [n for _, n in SCENARIOS[name][2].values()]
    _, info = env.reset(seed=0)
    assert "metrics" in info
    _, _, _, _, info = env.step(space.sample())
    parallel = env.unwrapped.par_env
    assert info["metrics"] == parallel.metrics
    assert set(parallel.tracker.measure(parallel.world)) < set(info["metrics"])


@pytest.mark.parametrize(("name", "continuous"), CASES, ids=CASE_IDS)
def test_25_steps_then_everyone_truncated(name, continuous):
    env = load(name).parallel_env(continuous_actions=continuous)
    env.reset(seed=1)
    rng = np.random.default_rng(1)
    for t in range(1, 26):
        _, rewards, terminations, truncations, infos = env.step(random_actions(env, rng))
        assert set(rewards) == set(env.possible_agents)
        assert not any(terminations.values())
        assert all(truncations.values()) == (t == 25) and any(truncations.values()) == (t == 25)
        metrics = [infos[agent]["metrics"] for agent in env.possible_agents]
        assert all(m == metrics[0] for m in metrics)
        assert all(type(value) is float for value in metrics[0].values())
    assert env.agents == []


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_observations_and_rewards_are_mpe2s(name):
    import mpe2

    ours = load(name).parallel_env()
    theirs = getattr(mpe2, SCENARIOS[name][1]).parallel_env(max_cycles=25, continuous_actions=True)
    obs_a, _ = ours.reset(seed=7)
    obs_b, _ = theirs.reset(seed=7)
    rng = np.random.default_rng(7)
    while ours.agents:
        actions = random_actions(ours, rng)
        for agent in ours.possible_agents:
            np.testing.assert_array_equal(obs_a[agent], obs_b[agent])
        obs_a, rew_a, *_ = ours.step(actions)
        obs_b, rew_b, *_ = theirs.step(actions)
        assert rew_a == rew_b


def test_out_of_range_actions_are_clipped_silently():
    module = load("simple_spread_v0")
    clipped, raw = module.parallel_env(), module.parallel_env()
    clipped.reset(seed=0)
    raw.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(5):
        actions = {agent: rng.uniform(-2, 3, 5).astype(np.float32) for agent in raw.agents}
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            obs_raw, *_ = raw.step(actions)
        obs_clip, *_ = clipped.step({agent: np.clip(a, 0, 1) for agent, a in actions.items()})
        for agent in raw.possible_agents:
            np.testing.assert_array_equal(obs_raw[agent], obs_clip[agent])


def test_keywords_reach_mpe2():
    spread = load("simple_spread_v0").parallel_env(N=5, local_ratio=0.0, max_cycles=7)
    assert len(spread.possible_agents) == 5 and spread.observation_space("agent_0").shape == (30,)
    spread.reset(seed=0)
    for _ in range(7):
        *_, truncations, _ = spread.step(noop_actions(spread))
    assert all(truncations.values())
    tag = load("simple_tag_v0").parallel_env(num_good=2, num_adversaries=4, num_obstacles=1)
    assert tag.possible_agents == [f"adversary_{i}" for i in range(4)] + ["agent_0", "agent_1"]
    assert len(load("simple_adversary_v0").parallel_env(N=3).possible_agents) == 4
    joint = gymnasium.make("sb3_maddpg/SimpleSpread-v0", continuous_actions=False, N=4)
    assert list(joint.action_space.nvec) == [5, 5, 5, 5]


def test_bad_arguments_name_the_problem():
    spread = load("simple_spread_v0")
    with pytest.raises(ValueError, match="render_mode"):
        spread.parallel_env(render_mode="ansi")
    with pytest.raises(ValueError, match="max_cycles"):
        spread.parallel_env(max_cycles=0)
    with pytest.raises(ValueError, match="local_ratio"):
        spread.parallel_env(local_ratio=1.5)
    with pytest.raises(ValueError, match="num_adversaries"):
        load("simple_tag_v0").parallel_env(num_adversaries=0)
    env = spread.parallel_env()
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"missing \['agent_2'\], unexpected \['agent_9'\]"):
        env.step({"agent_0": 0, "agent_1": 0, "agent_9": 0})


def test_rgb_array_render_is_headless():
    env = load("simple_tag_v0").parallel_env(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (700, 700, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()


# -- pure metric functions, hand-computed ------------------------------------------------------
def test_pairwise_distances():
    np.testing.assert_allclose(
        pairwise_distances(np.array([[0.0, 0.0], [3.0, 4.0]]), np.array([[0.0, 4.0]])), [[4.0], [3.0]]
    )


def test_collisions_exclude_self_and_count_pairs_once():
    size = np.full(3, 0.15)
    far = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    # Every disc overlaps itself: the original MPE benchmark would report 3 here.
    assert count_collisions_within(far, size) == 0
    assert count_collisions_within(far[:1], size[:1]) == 0
    assert count_collisions_within(np.array([[0.0, 0.0], [0.2, 0.0], [1.0, 1.0]]), size) == 1
    assert count_collisions_within(np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1]]), size) == 3
    # Contact is strict: centres exactly one diameter apart do not collide.
    assert count_collisions_within(np.array([[0.0, 0.0], [0.25, 0.0]]), np.array([0.125, 0.125])) == 0


def test_contacts_between_sets():
    prey, predators = np.array([[0.0, 0.0]]), np.array([[0.1, 0.0], [0.0, -0.12], [1.0, 1.0]])
    touching = contacts_between(prey, np.array([0.05]), predators, np.full(3, 0.075))
    np.testing.assert_array_equal(touching, [[True, True, False]])
    assert count_contacts_between(prey, np.array([0.05]), predators, np.full(3, 0.075)) == 2


def test_coverage_and_closest_distance():
    agents = np.array([[0.0, 0.0], [0.2, 0.0], [1.0, 1.0]])
    landmarks = np.array([[0.0, 0.0], [0.2, 0.0], [1.0, 1.5]])
    assert coverage_distance(agents, landmarks) == pytest.approx(0.5)
    np.testing.assert_array_equal(covered_landmarks(agents, landmarks, 0.1), [True, True, False])
    assert closest_distance(agents, np.array([3.0, 4.0])) == pytest.approx(np.hypot(2.0, 3.0))


def test_decoding_needs_a_strict_maximum_at_the_goal():
    assert decoded_correctly(np.array([0.0, 0.9, 0.1, 0.0]), 1)
    assert not decoded_correctly(np.array([0.0, 0.9, 0.1, 0.0]), 0)
    assert not decoded_correctly(np.zeros(4), 0)  # silence
    assert not decoded_correctly(np.array([0.5, 0.5, 0.0, 0.0]), 0)  # tie
    assert decoded_correctly(np.eye(4)[2], 2)
    assert squared_error(np.array([0.5, 0.5, 0.0, 0.0]), np.eye(4)[0]) == pytest.approx(0.5)


# -- metrics of hand-built world states --------------------------------------------------------
def _reset(name: str, **kwargs):
    env = load(name).parallel_env(**kwargs)
    env.reset(seed=0)
    return env, env.world


def test_speaker_listener_metrics_by_hand():
    env, world = _reset("simple_speaker_listener_v0")
    speaker = world.agents[0]
    listener, target = speaker.goal_a, speaker.goal_b
    place(target, (0.5, -0.5))
    place(listener, (0.53, -0.5))
    metrics = env.tracker.reset(world)
    assert metrics["target_distance"] == pytest.approx(0.03) and metrics["target_reached"] == 1.0
    place(listener, (0.5, -0.45))  # 0.05 > the landmark size 0.04
    metrics = env.tracker.update(world)
    assert metrics["target_reached"] == 0.0 and metrics["target_distance_mean"] == pytest.approx(0.05)
    assert metrics["target_touched"] == 1.0  # 0.05 < 0.04 + the listener's 0.075
    place(listener, (0.5, -0.4))
    metrics = env.tracker.update(world)
    assert metrics["target_distance_mean"] == pytest.approx((0.05 + 0.1) / 2) and metrics["target_touched"] == 1.0
    place(listener, (0.5, -0.38))  # 0.12 > 0.115
    metrics = env.tracker.update(world)
    assert metrics["target_touched"] == 0.0 and metrics["target_touched_ever"] == 1.0  # it got there earlier
    others = [landmark for landmark in world.landmarks if landmark is not target]
    place(others[0], (0.5, -0.2))
    place(others[1], (-0.5, 0.5))
    assert env.tracker.update(world)["target_nearest"] == 1.0  # 0.12 from the target, 0.18 from the next
    place(listener, (0.5, -0.3))  # 0.2 from the target, 0.1 from the other
    assert env.tracker.update(world)["target_nearest"] == 0.0
    place(listener, (0.5, 0.0))
    metrics = env.tracker.reset(world)  # a new episode starting away from the target
    assert metrics["target_touched_ever"] == 0.0
    assert env.tracker.update(world)["target_touched_ever"] == 0.0
    place(listener, (0.5, -0.45))
    assert env.tracker.update(world)["target_touched_ever"] == 1.0


def test_spread_metrics_by_hand():
    env, world = _reset("simple_spread_v0")
    layout = [(0, 0), (0.2, 0), (1, 1), (0, 0), (0.2, 0), (1, 1.5)]
    for entity, xy in zip(world.agents + world.landmarks, layout, strict=True):
        place(entity, xy)
    metrics = env.tracker.reset(world)
    assert metrics["landmark_distance"] == pytest.approx(0.5)
    assert metrics["occupied_landmarks"] == 2.0
    assert metrics["collisions_step"] == 1.0 and metrics["collisions"] == 0.0  # no step yet
    env.tracker.update(world)
    place(world.agents[1], (0.0, 0.1))  # now also within 0.3 of agent 0 only: still one pair
    place(world.agents[2], (0.1, 0.0))  # three mutually overlapping agents: three pairs
    metrics = env.tracker.update(world)
    assert metrics["collisions_step"] == 3.0 and metrics["collisions"] == 4.0
    for agent, xy in zip(world.agents, [(-1, -1), (0, 0), (1, 1)], strict=True):
        place(agent, xy)
    assert env.tracker.measure(world)["collisions_step"] == 0.0  # nobody counts a collision with itself


def test_push_metrics_by_hand():
    env, world = _reset("simple_push_v0")
    goal = world.agents[0].goal_a
    adversary, agent = world.agents
    place(goal, (0.0, 0.0))
    place(agent, (0.3, 0.4))
    place(adversary, (-0.6, 0.8))
    metrics = env.tracker.reset(world)
    assert metrics["agent_goal_distance"] == pytest.approx(0.5)
    assert metrics["adversary_goal_distance"] == pytest.approx(1.0)


def test_adversary_metrics_by_hand():
    env, world = _reset("simple_adversary_v0")
    goal = world.agents[0].goal_a
    decoy = next(landmark for landmark in world.landmarks if landmark is not goal)
    adversary, good_0, good_1 = world.agents
    place(goal, (0.0, 0.0))
    place(decoy, (1.0, 0.0))
    place(good_0, (0.1, 0.0))  # within 2 * 0.08 of the goal
    place(good_1, (1.0, 0.5))
    place(adversary, (0.0, -0.2))
    metrics = env.tracker.reset(world)
    assert metrics["good_target_distance"] == pytest.approx(0.1) and metrics["good_success"] == 1.0
    assert metrics["adversary_target_distance"] == pytest.approx(0.2) and metrics["adversary_success"] == 0.0
    assert metrics["landmarks_covered"] == 0.0
    place(good_1, (1.0, 0.15))
    place(adversary, (0.0, 0.15))
    metrics = env.tracker.measure(world)
    assert metrics["landmarks_covered"] == 1.0 and metrics["adversary_success"] == 1.0


def test_tag_metrics_by_hand():
    env, world = _reset("simple_tag_v0")
    *predators, prey = world.agents
    place(prey, (0.0, 0.0))
    for predator, xy in zip(predators, [(0.1, 0.0), (0.0, -0.12), (1.0, 1.0)], strict=True):
        place(predator, xy)
    assert env.tracker.reset(world) == {"touches_step": 2.0, "touches": 0.0}
    env.tracker.update(world)
    place(predators[2], (-0.1, 0.05))
    assert env.tracker.update(world) == {"touches_step": 3.0, "touches": 5.0}


def test_crypto_metrics_by_hand():
    env, world = _reset("simple_crypto_v0")
    goal = world.agents[0].goal_a.color
    goal_index, other = int(np.argmax(goal)), 1 - int(np.argmax(goal))
    eve, bob, _alice = world.agents
    bob.state.c = 0.2 + 0.6 * goal
    eve.state.c = np.eye(4)[other]
    metrics = env.tracker.reset(world)
    assert metrics["bob_correct"] == 1.0 and metrics["eve_correct"] == 0.0
    assert metrics["bob_error"] == pytest.approx(3 * 0.04 + 0.04)
    assert metrics["eve_error"] == pytest.approx(2.0)
    env.tracker.update(world)
    bob.state.c = np.zeros(4)
    metrics = env.tracker.update(world)
    assert metrics["bob_correct"] == 0.0 and metrics["bob_accuracy"] == 0.5 and metrics["eve_accuracy"] == 0.0
    assert goal[goal_index] == 1.0


# -- metrics against mpe2's own reward code, over random episodes ----------------------------
def test_spread_metrics_match_rewards():
    env = load("simple_spread_v0").parallel_env(local_ratio=0.5)
    total = 0.0
    for step in steps(env, seed=0, episodes=4):
        if step is None:
            collisions, distances = 0.0, []
            continue
        _, rewards, metrics = step
        # sum_i r_i = 0.5 * N * G + 0.5 * sum_i L_i, with G = -distance and sum_i L_i = -2 * pairs
        expected = -0.5 * 3 * metrics["landmark_distance"] - metrics["collisions_step"]
        assert sum(rewards.values()) == pytest.approx(expected)
        collisions += metrics["collisions_step"]
        distances.append(metrics["landmark_distance"])
        assert metrics["collisions"] == collisions
        assert metrics["landmark_distance_mean"] == pytest.approx(np.mean(distances))
        total += metrics["collisions_step"]
    assert total > 0  # the episodes did exercise collisions


def test_tag_metrics_match_rewards():
    env = load("simple_tag_v0").parallel_env()
    touched = 0.0
    for step in steps(env, seed=0, episodes=12):
        if step is None:
            episode_touches = 0.0
            continue
        _, rewards, metrics = step
        assert rewards["adversary_0"] == pytest.approx(10.0 * metrics["touches_step"])
        episode_touches += metrics["touches_step"]
        assert metrics["touches"] == episode_touches
        touched += metrics["touches_step"]
    assert touched > 0


def test_speaker_listener_push_adversary_metrics_match_rewards():
    for _, rewards, metrics in episode_steps(load("simple_speaker_listener_v0").parallel_env(), seed=0):
        assert rewards["speaker_0"] == rewards["listener_0"] == pytest.approx(-(metrics["target_distance"] ** 2))
    for _, rewards, metrics in episode_steps(load("simple_push_v0").parallel_env(), seed=0):
        assert rewards["agent_0"] == pytest.approx(-metrics["agent_goal_distance"])
        assert rewards["adversary_0"] == pytest.approx(
            metrics["agent_goal_distance"] - metrics["adversary_goal_distance"]
        )
    for _, rewards, metrics in episode_steps(load("simple_adversary_v0").parallel_env(), seed=0):
        assert rewards["adversary_0"] == pytest.approx(-metrics["adversary_target_distance"])
        good = -metrics["good_target_distance"] + metrics["adversary_target_distance"]
        assert rewards["agent_0"] == rewards["agent_1"] == pytest.approx(good)


def test_crypto_metrics_match_rewards_and_discrete_choices():
    for _, rewards, metrics in episode_steps(load("simple_crypto_v0").parallel_env(), seed=0):
        assert rewards["eve_0"] == pytest.approx(-metrics["eve_error"])
        assert rewards["bob_0"] == rewards["alice_0"] == pytest.approx(metrics["eve_error"] - metrics["bob_error"])
    env = load("simple_crypto_v0").parallel_env(continuous_actions=False)
    correct = []
    for actions, _, metrics in episode_steps(env, seed=0, episodes=2):
        goal_index = int(np.argmax(env.world.agents[0].goal_a.color))
        assert metrics["bob_correct"] == float(actions["bob_0"] == goal_index)
        assert metrics["eve_correct"] == float(actions["eve_0"] == goal_index)
        correct.append(metrics["bob_correct"])
    assert metrics["bob_accuracy"] == pytest.approx(np.mean(correct[25:]))
