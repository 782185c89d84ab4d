"""The envs refuse NaN or inf actions before touching their state, name the agent, and stay usable;
integer-valued options refuse non-integers."""

import gymnasium as gym
import numpy as np
import pytest
from pettingzoo.utils.env import ParallelEnv

import sb3_maddpg  # noqa: F401  (registers the ids)
from sb3_maddpg.envs.checks import check_finite_actions, check_integer_actions, integer_option
from sb3_maddpg.envs.registration import env_ids
from sb3_maddpg.envs.rover.rover_domain_v0 import batched_env


def _twins(env_id, **kwargs):
    """Two envs of one id, reset with one seed: one is given the bad action, the other never sees it."""
    envs = [gym.make(env_id, **kwargs) for _ in range(2)]
    for env in envs:
        env.reset(seed=3)
        env.action_space.seed(3)
    return envs


def _poisoned(env, value, agent):
    action = env.action_space.sample()
    if np.issubdtype(action.dtype, np.integer):
        action = action.astype(np.float64)
    action[agent] = value  # a whole row: the agent's first entries may be ignored by the env (mpe2's no-op)
    return action


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
@pytest.mark.parametrize("env_id", env_ids())
def test_a_non_finite_action_is_refused_and_changes_nothing(env_id, value):
    env, twin = _twins(env_id)
    agent = env.unwrapped.agents[-1]
    with pytest.raises(ValueError, match=f"agent {agent!r}"):
        env.step(_poisoned(env, value, -1))
    # The refused step left nothing behind: the env steps on exactly as its twin that never saw it.
    for _ in range(3):
        action = env.action_space.sample()
        twin.action_space.sample()
        obs, reward, *_ = env.step(action)
        twin_obs, twin_reward, *_ = twin.step(action)
        assert np.isfinite(obs).all() and np.isfinite(reward)
        np.testing.assert_array_equal(obs, twin_obs)
        assert reward == twin_reward


@pytest.mark.parametrize("env_id", env_ids())
def test_the_parallel_env_refuses_a_non_finite_action_itself(env_id):
    """Not only the joint adapter: each family's own step refuses it (PettingZoo users step it directly)."""
    par_env = gym.make(env_id).unwrapped.par_env
    assert isinstance(par_env, ParallelEnv)
    par_env.reset(seed=0)
    actions = {agent: par_env.action_space(agent).sample() for agent in par_env.agents}
    bad_agent = par_env.agents[0]
    actions[bad_agent] = np.full(np.shape(actions[bad_agent]) or (), np.nan)
    with pytest.raises(ValueError, match=f"agent {bad_agent!r}"):
        par_env.step(actions)
    valid = {agent: par_env.action_space(agent).sample() for agent in par_env.agents}
    obs, rewards, *_ = par_env.step(valid)
    assert all(np.isfinite(o).all() for o in obs.values()) and all(np.isfinite(list(rewards.values())))


@pytest.mark.parametrize("env_id", [i for i in env_ids() if "PressurePlate" in i])
def test_discrete_actions_must_be_integers(env_id):
    env = gym.make(env_id)
    env.reset(seed=0)
    action = env.action_space.sample().astype(np.float64)
    action[1] = 2.7
    with pytest.raises(ValueError, match="agent 'agent_1' is 2.7: discrete actions are integers"):
        env.step(action)
    action[1] = 9
    with pytest.raises(ValueError, match=r"agent 'agent_1' is 9: it must be in \[0, 5\)"):
        env.step(action)
    action[1] = 2.0  # an integral float is an integer
    env.step(action)


def test_batched_rover_worlds_refuse_a_non_finite_action():
    batch, twin = batched_env(n_envs=3), batched_env(n_envs=3)
    batch.reset(seeds=[0, 1, 2])
    twin.reset(seeds=[0, 1, 2])
    actions = np.random.default_rng(0).uniform(-1, 1, (3, batch.n_rovers, 2))
    bad = actions.copy()
    bad[2, 1, 0] = np.nan
    with pytest.raises(ValueError, match="agent 'rover_1'"):
        batch.step(bad)
    np.testing.assert_array_equal(batch.step(actions)[0], twin.step(actions)[0])


@pytest.mark.parametrize(
    ("env_id", "kwargs", "message"),
    [
        ("sb3_maddpg/ImageTracing-v0", dict(n_agents=2.7), "n_agents must be a positive integer, got 2.7"),
        ("sb3_maddpg/ImageTracing-v0", dict(max_cycles=25.5), "max_cycles must be a positive integer"),
        ("sb3_maddpg/ImageTracing-v0", dict(n_neighbors=1.5), "n_neighbors must be a non-negative integer"),
        ("sb3_maddpg/ImageTracing-v0", dict(agent_radius=np.nan), "agent_radius must be > 0"),
        ("sb3_maddpg/ImageTracing-v0", dict(render_size=100.5), "render_size must be a positive integer"),
        ("sb3_maddpg/RoverDomain-v0", dict(distance_power=-1), "distance_power must be >= 0"),
        ("sb3_maddpg/RoverDomain-v0", dict(distance_power=np.nan), "distance_power must be >= 0"),
        ("sb3_maddpg/RoverDomain-v0", dict(n_rovers=3.5), "n_rovers must be a positive integer"),
        ("sb3_maddpg/RoverDomain-v0", dict(coupling=1.5), "coupling must be an integer"),
        ("sb3_maddpg/RoverDomain-v0", dict(width=np.inf), "width must be > 0"),
        ("sb3_maddpg/PressurePlate-linear-4p-v0", dict(max_cycles=10.5), "max_cycles must be a positive integer"),
        ("sb3_maddpg/PressurePlate-linear-4p-v0", dict(sensor_range=4.5), "sensor_range must be a non-negative"),
        ("sb3_maddpg/PressurePlateTimed-v0", dict(plate_access=[(0, 1.5), (1, 2)]), "hold_steps must be"),
    ],
)
def test_bad_options_are_refused(env_id, kwargs, message):
    with pytest.raises(ValueError, match=message):
        gym.make(env_id, **kwargs)


def test_integral_floats_are_integers():
    assert gym.make("sb3_maddpg/ImageTracing-v0", n_agents=3.0).unwrapped.agent_spec.n_agents == 3
    assert integer_option("n", np.int64(4), 1) == 4
    with pytest.raises(ValueError, match="must be an integer"):
        integer_option("n", True)


def test_the_helpers_check_dicts_arrays_and_big_finite_values():
    agents = ["a", "b"]
    check_finite_actions({"a": 1, "b": np.array([0.5, 0.2])}, agents)
    check_finite_actions(np.array([[1e308, 1e308], [1e308, 1e308]]), agents)  # the sum overflows; each is finite
    with pytest.raises(ValueError, match="agent 'b'"):
        check_finite_actions({"a": np.zeros(2), "b": np.array([np.inf, 0.0])}, agents)
    with pytest.raises(ValueError, match="agent 'a'"):
        check_finite_actions(np.array([[np.nan, 0.0], [0.0, 0.0]]), agents)
    np.testing.assert_array_equal(check_integer_actions(np.array([1.0, 3.0]), agents, 4), [1, 3])


@pytest.mark.parametrize(
    "actions, message",
    [
        (np.array([1, 1 + 1j]), r"agent 'b' is \(1\+1j\), a complex number: discrete actions are integers"),
        (np.array([1 + 0j, 2]), r"agent 'a' is \(1\+0j\), a complex number"),
        (np.array(["1", "2"]), r"agent 'a' is the string '1': discrete actions are integers"),
        ([1, "1"], r"agent 'b' is the string '1'"),  # numpy made both text: the agent that gave the string is named
        (np.array([0, None], dtype=object), "agent 'b' is None: discrete actions are integers"),
        (np.array([0.0, 1.5]), "agent 'b' is 1.5: discrete actions are integers"),
        (np.array([1, np.iinfo(np.uint64).max], dtype=np.uint64), r"agent 'b' is 18446744073709551615: it must be in"),
        (np.array([1e20, 0.0]), r"agent 'a' is 100000000000000000000: it must be in \[0, 4\)"),
    ],
)
def test_discrete_actions_that_are_not_integers_are_refused_naming_the_agent(actions, message):
    """``1+1j`` and ``"1"`` were taken as the action 1, and the largest uint64 was reported as -1."""
    with pytest.raises(ValueError, match=message):
        check_integer_actions(actions, ["a", "b"], 4)


def test_integer_actions_of_every_integer_kind_are_kept():
    agents = ["a", "b"]
    for actions in (np.array([1, 3], dtype=np.uint64), np.array([1, 3], dtype=object), [np.int8(1), 3.0]):
        np.testing.assert_array_equal(check_integer_actions(actions, agents, 4), [1, 3])
    with pytest.raises(ValueError, match="agent 'a' is 18446744073709551615: it is outside int64's range"):
        check_integer_actions(np.array([2**64 - 1, 0], dtype=np.uint64), agents)  # no range given: int64's
    np.testing.assert_array_equal(check_integer_actions(np.array([-3, 1]), agents), [-3, 1])


@pytest.mark.parametrize("value", [1 + 1j, "1"])
def test_an_env_refuses_a_complex_or_string_discrete_action(value):
    env = gym.make("sb3_maddpg/PressurePlate-linear-4p-v0")
    env.reset(seed=0)
    action = env.action_space.sample().astype(object)
    action[1] = value
    with pytest.raises(ValueError, match="agent 'agent_1' is .*discrete actions are integers"):
        env.step(action)
