"""Fuzz every registered id's step with generated actions: in bounds, out of bounds, the wrong shape,
NaN and inf. Each step gives a finite result or a clear ``ValueError``, and never a broken env: after
a refused action the env steps on, with finite results."""

import gymnasium as gym
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import sb3_maddpg  # noqa: F401  (registers the ids)
from sb3_maddpg.envs.registration import env_ids

KINDS = ("in_bounds", "out_of_bounds", "wrong_shape", "nan", "inf", "fractional")


def _action(space: gym.Space, kind: str, rng: np.random.Generator) -> np.ndarray:
    if isinstance(space, gym.spaces.MultiDiscrete):
        action = rng.integers(0, space.nvec).astype(np.int64)
    else:
        action = rng.uniform(space.low, space.high).astype(np.float32)
    agent = rng.integers(len(action))
    if kind == "out_of_bounds":
        return action * 1e6 + (space.nvec if isinstance(space, gym.spaces.MultiDiscrete) else 0)
    if kind == "wrong_shape":
        return np.resize(action, (action.size + int(rng.integers(1, 3)),))
    if kind in ("nan", "inf", "fractional"):
        action = action.astype(np.float64)
        flat = action.reshape(len(action), -1)
        flat[agent, rng.integers(flat.shape[1])] = {"nan": np.nan, "inf": -np.inf, "fractional": 0.5}[kind]
        if kind == "fractional" and not isinstance(space, gym.spaces.MultiDiscrete):
            flat[agent] = 0.5  # in bounds for a Box: a valid action
    return action


@pytest.fixture(scope="module", params=env_ids())
def env(request):
    env = gym.make(request.param)
    env.reset(seed=0)
    return env


def _assert_finite(step):
    obs, reward, terminated, truncated, info = step
    assert np.isfinite(obs).all() and np.isfinite(reward)
    assert np.isfinite(info["agent_rewards"]).all()
    return terminated or truncated


@pytest.mark.filterwarnings("error::RuntimeWarning")  # a NaN computed inside the env would warn
@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kinds=st.lists(st.sampled_from(KINDS), min_size=1, max_size=6), seed=st.integers(0, 2**16))
def test_every_step_is_finite_or_a_clear_error_and_the_env_survives(env, kinds, seed):
    rng = np.random.default_rng(seed)
    space = env.action_space
    for kind in kinds:
        action = _action(space, kind, rng)
        try:
            ended = _assert_finite(env.step(action))
        except ValueError as error:
            assert kind != "in_bounds", f"a valid action was refused: {error}"
            assert len(str(error)) > 20
            ended = False
        else:  # accepted: only valid actions, and out-of-bounds moves (clipped into the box)
            box = isinstance(space, gym.spaces.Box)
            assert kind == "in_bounds" or (box and kind in ("out_of_bounds", "fractional")), f"{kind} accepted"
        # Whatever happened, the env still takes a valid action.
        if not ended:
            ended = _assert_finite(env.step(_action(space, "in_bounds", rng)))
        if ended:
            env.reset(seed=int(rng.integers(2**16)))


@pytest.mark.parametrize("kind", ["nan", "inf", "wrong_shape"])
def test_malformed_actions_are_always_refused(env, kind):
    rng = np.random.default_rng(1)
    with pytest.raises(ValueError):
        env.step(_action(env.action_space, kind, rng))
    if _assert_finite(env.step(_action(env.action_space, "in_bounds", rng))):
        env.reset(seed=1)
