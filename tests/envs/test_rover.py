"""The rover domain (sb3_maddpg.envs.rover): hand-computed rewards and sensors, API, shaping, metrics."""

from __future__ import annotations

import math

import gymnasium
import numpy as np
import pettingzoo
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import sb3_maddpg.envs  # noqa: F401  (registers the ids)
from sb3_maddpg.envs.rover import rewards, sensors
from sb3_maddpg.envs.rover.rover_domain_v0 import RoverDomainEnv, parallel_env, raw_env
from sb3_maddpg.envs.rover.rover_domain_v0 import env as aec_env

ENV_ID = "sb3_maddpg/RoverDomain-v0"
POI = np.array([[10.0, 10.0]])
ONE = np.array([1.0])


def polar(distance: float, degrees: float, origin=(15.0, 15.0)) -> list[float]:
    angle = math.radians(degrees)
    return [origin[0] + distance * math.cos(angle), origin[1] + distance * math.sin(angle)]


def trajectory(*steps) -> np.ndarray:
    """(n_steps, n_rovers, 2) from per-step lists of rover positions."""
    return np.array(steps, dtype=np.float64)


# -- rewards, hand-computed ---------------------------------------------------------------------
def test_one_rover_at_a_poi_scores_nothing_under_coupling_two():
    path = trajectory([[10.0, 10.0], [25.0, 25.0]])
    assert rewards.global_reward(path, POI, ONE, coupling=2) == 0.0
    # Alone in the world it cannot observe either; with coupling 1 it scores V / max(d, 1) = 1.
    assert rewards.global_reward(path[:, :1], POI, ONE, coupling=2) == 0.0
    assert rewards.global_reward(path, POI, ONE, coupling=1) == pytest.approx(1.0)


def test_two_rovers_give_the_expected_g_and_d():
    # Distances 2 and 3: G = V / mean(2, 3) = 3 / 2.5 = 1.2 with V = 3; each rover's D is all of G.
    path = trajectory([[10.0, 12.0], [13.0, 10.0]])
    value = np.array([3.0])
    assert rewards.global_reward(path, POI, value) == pytest.approx(1.2)
    assert rewards.trajectory_rewards(path, POI, value, "difference") == pytest.approx([1.2, 1.2])
    assert rewards.trajectory_rewards(path, POI, value, "global") == pytest.approx([1.2, 1.2])
    # Binary capture: the observed share of the total value (3 of 3 + 1).
    two_pois = np.array([[10.0, 10.0], [28.0, 28.0]])
    binary = rewards.global_reward(path, two_pois, np.array([3.0, 1.0]), capture="binary")
    assert binary == pytest.approx(0.75)


def test_a_redundant_third_rover_gets_zero_difference():
    # Third rover outside the activation distance (5 > 4): nothing changes without it.
    far_third = trajectory([[10.0, 12.0], [13.0, 10.0], [15.0, 10.0]])
    assert rewards.trajectory_rewards(far_third, POI, ONE, "difference") == pytest.approx([0.4, 0.4, 0.0])
    # Third rover inside (3.5) but not among the two closest: G = 1 / 2.5 still, and D_3 = 0, while
    # removing a closer rover lets the third step in: D_1 = 0.4 - 1 / mean(3, 3.5), D_2 = 0.4 - 1 / mean(2, 3.5).
    near_third = trajectory([[10.0, 12.0], [13.0, 10.0], [10.0, 6.5]])
    expected = [0.4 - 1 / 3.25, 0.4 - 1 / 2.75, 0.0]
    assert rewards.trajectory_rewards(near_third, POI, ONE, "difference") == pytest.approx(expected)


def test_dpp_credits_a_rover_waiting_alone_at_a_poi():
    # Rover 0 alone at distance 2: D = 0, but one counterfactual partner at its place gives V / 2.
    path = trajectory([[10.0, 12.0], [25.0, 25.0]])
    assert rewards.trajectory_rewards(path, POI, ONE, "difference") == pytest.approx([0.0, 0.0])
    assert rewards.trajectory_rewards(path, POI, ONE, "dpp") == pytest.approx([0.5, 0.0])
    # When D already captures the contribution D++ keeps D.
    pair = trajectory([[10.0, 12.0], [13.0, 10.0]])
    assert rewards.trajectory_rewards(pair, POI, ONE, "dpp") == pytest.approx([0.4, 0.4])


def test_dpp_uses_the_fewest_partners_that_beat_d():
    # Coupling 3, rover 0 alone at distance 2: one copy is not enough (2 observers < 3), two copies
    # are: D++(2) = V / mean(2, 2, 2) / 2 = 0.25.
    path = trajectory([[10.0, 12.0], [25.0, 25.0], [25.0, 26.0]])
    dpp = rewards.trajectory_rewards(path, POI, ONE, "dpp", coupling=3)
    assert dpp == pytest.approx([0.25, 0.0, 0.0])


def test_each_poi_counts_once_at_its_best_step():
    first = [[10.0, 12.0], [13.0, 10.0]]  # 1 / 2.5
    second = [[10.0, 11.0], [10.0, 9.0]]  # 1 / mean(1, 1) = 1
    path = trajectory(first, second, first)
    assert rewards.global_reward(path, POI, ONE) == pytest.approx(1.0)
    # Distances below 1 are clipped: two rovers on the POI give exactly V.
    on_top = trajectory([[10.0, 10.0], [10.2, 10.0]])
    assert rewards.global_reward(on_top, POI, ONE) == pytest.approx(1.0)


def test_activation_distance_is_inclusive():
    at_edge = trajectory([[14.0, 10.0], [10.0, 6.0]])
    assert rewards.global_reward(at_edge, POI, ONE) == pytest.approx(0.25)
    beyond = trajectory([[14.01, 10.0], [10.0, 6.0]])
    assert rewards.global_reward(beyond, POI, ONE) == 0.0


def test_local_reward_ignores_the_coupling():
    path = trajectory([[10.0, 12.0], [25.0, 25.0]])
    assert rewards.trajectory_rewards(path, POI, ONE, "local") == pytest.approx([0.5, 0.0])
    assert rewards.trajectory_rewards(path, POI, ONE, "local", capture="binary") == pytest.approx([1.0, 0.0])


def test_unknown_reward_names_are_rejected():
    with pytest.raises(ValueError, match="reward_type must be one of"):
        rewards.trajectory_rewards(trajectory([[0.0, 0.0]]), POI, ONE, "team")
    with pytest.raises(ValueError, match="capture must be one of"):
        rewards.poi_step_values(np.zeros((2, 1)), ONE, capture="sparse")


# -- sensors, hand-computed ---------------------------------------------------------------------
@pytest.mark.parametrize(
    ("degrees", "sector"),
    [(0.0, 0), (10.0, 0), (19.9, 0), (20.0, 1), (90.0, 4), (100.0, 5), (180.0, 9), (340.0, 17), (359.0, 17)],
)
def test_sector_assignment(degrees, sector):
    assert sensors.sector_of_angle(degrees, 18) == sector
    angle = math.radians(degrees)
    assert sensors.sector_indices(np.array(math.cos(angle)), np.array(math.sin(angle)), 18) == sector


def test_sector_angles_wrap():
    assert sensors.sector_of_angle(np.array([360.0, -1.0, 380.0, 720.0]), 18).tolist() == [0, 17, 1, 0]
    assert sensors.sector_indices(np.array([0.0, -1.0]), np.array([0.0, -1e-300]), 18).tolist() == [0, 9]


def test_wall_readings_at_and_beyond_the_radius():
    rover = np.array([[10.0, 25.0]])
    # east 20 (exactly the radius: seen), north 5, west 10, south 25 (beyond: -1).
    assert sensors.wall_distances(rover, 30.0, 30.0, 20.0).tolist() == [[20.0, 5.0, 10.0, -1.0]]
    assert sensors.wall_distances(rover, 30.0, 30.0, 19.99).tolist() == [[-1.0, 5.0, 10.0, -1.0]]
    observation = sensors.rover_observations(rover, np.array([[0.0, 0.0]]), ONE, 30.0, 30.0)
    assert observation[0, 36:].tolist() == [20.0, 5.0, 10.0, -1.0]


def test_sector_readings_summed():
    rovers = np.array([[15.0, 15.0], [18.0, 15.0]])  # the other rover at 3, 0 degrees
    pois = np.array([polar(2.0, 20.0), polar(4.0, 30.0), polar(0.5, 200.0), polar(21.0, 90.0)])
    values = np.array([3.0, 2.0, 5.0, 7.0])
    obs = sensors.rover_observations(rovers, pois, values, 40.0, 40.0)[0]
    expected = np.zeros(36)
    expected[0] = 1.0 / 9.0  # rover channel, sector 0
    expected[18 + 1] = 3.0 / 4.0 + 2.0 / 16.0  # POIs at 20 and 30 degrees share sector 1
    expected[18 + 10] = 5.0  # 0.5 is clipped to 1: 5 / 1; the POI at 21 is out of range
    np.testing.assert_allclose(obs[:36], expected, rtol=1e-6)
    assert obs.dtype == np.float32 and obs.shape == (40,)


def test_sector_readings_density_and_closest():
    rovers = np.array([[15.0, 15.0], [18.0, 15.0]])
    pois = np.array([polar(2.0, 20.0), polar(4.0, 30.0)])
    values = np.array([3.0, 2.0])
    density = sensors.rover_observations(rovers, pois, values, 40.0, 40.0, sensor_model="density")[0]
    assert density[19] == pytest.approx((3.0 / 4.0 + 2.0 / 16.0) / 2.0)
    closest = sensors.rover_observations(rovers, pois, values, 40.0, 40.0, sensor_model="closest")[0]
    assert closest[19] == pytest.approx(3.0 / 4.0)
    far_first = sensors.rover_observations(rovers, pois[::-1], values[::-1], 40.0, 40.0, sensor_model="closest")[0]
    assert far_first[19] == pytest.approx(3.0 / 4.0)
    # The rover paper's written form 1 / L: distance_power 1.
    linear = sensors.rover_observations(rovers, pois, values, 40.0, 40.0, distance_power=1.0)[0]
    assert linear[19] == pytest.approx(3.0 / 2.0 + 2.0 / 4.0)


# -- the env ------------------------------------------------------------------------------------
CONFIGS = [
    {},
    {"reward": "difference", "sensor_model": "density"},
    {"reward": "dpp", "sensor_model": "closest", "capture": "binary"},
    {"reward": "local", "reward_timing": "final", "n_rovers": 6, "n_pois": 5, "coupling": 3},
]


@pytest.mark.parametrize("kwargs", CONFIGS, ids=lambda kw: "-".join(map(str, kw.values())) or "defaults")
def test_pettingzoo_api_and_seeding(kwargs):
    parallel_api_test(parallel_env(**kwargs), num_cycles=120)
    parallel_seed_test(lambda: parallel_env(**kwargs), num_cycles=120)


def test_aec_form():
    assert raw_env is RoverDomainEnv
    api_test(aec_env(), num_cycles=60)


def test_joint_form_passes_the_checkers():
    env = gymnasium.make(ENV_ID)
    assert env.observation_space.shape == (4, 40)
    assert env.action_space.shape == (4, 2)
    assert env.unwrapped.agent_spec.state_dim == 48
    sb3_check_env(gymnasium.make(ENV_ID), warn=True)
    gym_check_env(gymnasium.make(ENV_ID, render_mode="rgb_array").unwrapped)
    assert isinstance(pettingzoo.make("parallel", ENV_ID, reward="dpp"), RoverDomainEnv)


def test_defaults_follow_the_rover_paper():
    env = parallel_env()
    assert env.possible_agents == ["rover_0", "rover_1", "rover_2", "rover_3"]
    assert env.observation_space("rover_0").shape == (40,)
    space = env.action_space("rover_0")
    assert space.shape == (2,) and space.low.tolist() == [-1, -1] and space.high.tolist() == [1, 1]
    assert (env.width, env.height, env.n_pois, env.coupling) == (30.0, 30.0, 10, 2)
    assert (env.activation_distance, env.observation_radius, env.max_cycles) == (4.0, 20.0, 50)
    for seed in range(5):
        env.reset(seed=seed)
        centre = np.array([15.0, 15.0])
        assert np.linalg.norm(env._rover_positions - centre, axis=1).max() <= 1.0
        assert np.linalg.norm(env._poi_positions - centre, axis=1).min() >= 6.0
    steps = 0
    env.reset(seed=0)
    while env.agents:
        _, _, terminations, truncations, _ = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        steps += 1
    assert steps == 50 and all(truncations.values()) and not any(terminations.values())


def test_observations_match_the_pure_sensor_function():
    env = parallel_env(sensor_model="closest")
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(3)
    for _ in range(5):
        obs, *_ = env.step({a: rng.uniform(-1, 1, 2) for a in env.agents})
    expected = sensors.rover_observations(
        env._rover_positions, env._poi_positions, env.poi_values, 30.0, 30.0, sensor_model="closest"
    )
    np.testing.assert_array_equal(np.stack([obs[a] for a in env.possible_agents]), expected)


def test_moves_are_clipped_to_the_action_bound_and_the_world():
    env = parallel_env(rover_positions=[[15, 15], [15, 15], [0.5, 0.5], [29.5, 15]])
    env.reset(seed=0)
    env.step({"rover_0": [5.0, -0.5], "rover_1": [0.25, 0.0], "rover_2": [-1, -1], "rover_3": [1, 0]})
    np.testing.assert_allclose(env._rover_positions, [[16, 14.5], [15.25, 15], [0, 0], [30, 15]])


def scripted_walk(env, seed: int):
    """Rovers walk in groups of ``coupling`` from POI to POI (with noise, so they arrive apart).

    :return: the positions after each step, the step rewards, the last infos
    """
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    positions, step_rewards, infos = [], [], None
    group = np.arange(env.n_rovers) // env.coupling
    n_groups = int(group.max()) + 1
    target = group % env.n_pois
    while env.agents:
        offsets = env._poi_positions[target] - env._rover_positions
        actions = np.clip(offsets, -1, 1) + rng.normal(0, 0.3, offsets.shape)
        _, rew, _, _, infos = env.step(dict(zip(env.agents, actions, strict=True)))
        positions.append(env._rover_positions.copy())
        step_rewards.append([rew[a] for a in env.possible_agents])
        reached = np.linalg.norm(env._poi_positions[target] - env._rover_positions, axis=1) < 0.5
        group_reached = np.array([reached[group == g].all() for g in range(n_groups)])[group]
        target = np.where(group_reached, (target + n_groups) % env.n_pois, target)
    return np.array(positions), np.array(step_rewards), infos


@pytest.mark.parametrize("reward", rewards.REWARD_TYPES)
@pytest.mark.parametrize(("capture", "coupling"), [("continuous", 2), ("binary", 2), ("continuous", 3)])
def test_step_rewards_sum_to_the_episode_reward(reward, capture, coupling):
    env = parallel_env(reward=reward, capture=capture, coupling=coupling, n_rovers=2 * coupling)
    positions, step_rewards, infos = scripted_walk(env, seed=1)

    def episode_rewards(kind: str, steps: int) -> np.ndarray:
        return rewards.trajectory_rewards(
            positions[:steps], env._poi_positions, env.poi_values, kind, coupling=coupling, capture=capture
        )

    # After every step the rewards so far add up to the episode reward of the trajectory so far.
    so_far = step_rewards.cumsum(axis=0)
    for t in range(len(positions)):
        np.testing.assert_allclose(so_far[t], episode_rewards(reward, t + 1), atol=1e-9)
    team_g = rewards.global_reward(positions, env._poi_positions, env.poi_values, coupling=coupling, capture=capture)
    assert team_g > 0  # the walk does observe POIs, so the checks are not vacuous
    assert infos["rover_0"]["metrics"]["global_reward"] == pytest.approx(team_g)
    if reward == "global":
        assert (step_rewards >= -1e-12).all()  # the running max never drops
    if reward == "dpp":  # a rover arriving before its partners is credited by D++ and not by D
        difference = np.array([episode_rewards("difference", t + 1) for t in range(len(positions))])
        assert (np.abs(so_far - difference) > 1e-6).any()


def test_final_timing_pays_the_episode_reward_on_the_last_step():
    env = parallel_env(reward="difference", reward_timing="final")
    positions, step_rewards, _ = scripted_walk(env, seed=2)
    assert not step_rewards[:-1].any()
    expected = rewards.trajectory_rewards(positions, env._poi_positions, env.poi_values, "difference")
    np.testing.assert_allclose(step_rewards[-1], expected)


def test_metrics_reach_the_oracle_of_ten_pois():
    env = parallel_env()
    centre = np.array([15.0, 15.0])
    pois = centre + 0.4 * np.stack([np.cos(np.arange(10)), np.sin(np.arange(10))], axis=1)
    _, infos = env.reset(seed=0, options={"rover_positions": np.tile(centre, (4, 1)), "poi_positions": pois})
    assert infos["rover_2"]["metrics"] == {"pois_observed": 0.0, "global_reward": 0.0}
    _, rew, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    assert infos["rover_2"]["metrics"] == {"pois_observed": 10.0, "global_reward": pytest.approx(10.0)}
    assert rew["rover_0"] == pytest.approx(10.0)
    state = env.state()
    assert state.shape == env.state_space.shape == (48,)
    np.testing.assert_allclose(state[:8], np.tile(centre, 4))
    np.testing.assert_allclose(state[8:28], pois.ravel(), rtol=1e-6)
    assert state[28:38].tolist() == [1.0] * 10 and state[38:].tolist() == [1.0] * 10
    assert env.state_space.contains(state)


def test_random_play_stays_in_the_spaces():
    env = parallel_env()
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(4)
    observation_space = env.observation_space("rover_0")
    while env.agents:
        assert all(observation_space.contains(o) for o in obs.values())
        assert env.state_space.contains(env.state())
        obs, *_ = env.step({a: rng.uniform(-1, 1, 2).astype(np.float32) for a in env.agents})


def test_render_rgb_array():
    env = parallel_env(render_mode="rgb_array", render_size=120)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (120, 120, 3) and image.dtype == np.uint8 and image.std() > 0
    assert parallel_env().render() is None


def test_every_number_is_configurable():
    env = parallel_env(n_rovers=3, n_pois=4, width=50.0, height=20.0, n_sectors=8, observation_radius=8.0, max_cycles=7)
    obs, _ = env.reset(seed=0)
    assert obs["rover_2"].shape == (20,) and env.state_space.shape == (3 * 2 + 4 * 2 + 4 + 4,)
    count = 0
    while env.agents:
        env.step({a: np.ones(2) for a in env.agents})
        count += 1
    assert count == 7


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"sensor_model": "nearest"}, "sensor_model must be one of"),
        ({"reward": "team"}, "reward must be one of"),
        ({"coupling": 5}, "coupling must be an integer"),
        ({"poi_values": [1.0, 2.0]}, "poi_values must be one number or 10"),
        ({"poi_values": 0.0}, "must be finite and > 0"),
        ({"poi_min_center_distance": 15.0}, "leaves too little room"),
        ({"rover_positions": [[1, 1]]}, r"rover_positions must have shape \(4, 2\)"),
        ({"activation_distance": 0}, "activation_distance must be > 0"),
    ],
)
def test_bad_configuration_is_explained(kwargs, message):
    with pytest.raises(ValueError, match=message):
        RoverDomainEnv(**kwargs)


def test_bad_steps_are_explained():
    env = parallel_env()
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})
    env.reset(seed=0)
    with pytest.raises(KeyError, match="No action for 'rover_3'"):
        env.step({a: np.zeros(2) for a in env.agents[:3]})
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step({a: np.array([np.nan, 0.0]) for a in env.agents})
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        env.step({a: np.zeros(3) for a in env.agents})
