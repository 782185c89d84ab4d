"""Env options whose memory or time would explode are refused above a documented limit, and counts that
are not whole numbers are refused (envs/mpe/_base.py, envs/pressureplate/sensors.py)."""

import math

import gymnasium as gym
import pytest

import sb3_maddpg  # noqa: F401
from sb3_maddpg.envs.mpe._base import MAX_ENTITIES
from sb3_maddpg.envs.pressureplate.sensors import MAX_SENSOR_RANGE


@pytest.mark.parametrize(
    ("env_id", "options", "message"),
    [
        ("sb3_maddpg/SimpleSpread-v0", dict(N=1000), r"N \(agents and landmarks\)=1000 is above the limit of 100"),
        ("sb3_maddpg/SimpleSpread-v0", dict(N=math.inf), r"N \(agents and landmarks\) must be a positive integer"),
        ("sb3_maddpg/SimpleAdversary-v0", dict(N=MAX_ENTITIES + 1), r"is above the limit of 100 entities"),
        ("sb3_maddpg/SimpleTag-v0", dict(num_obstacles=10**6), r"num_obstacles=1000000 is above the limit"),
        ("sb3_maddpg/SimpleTag-v0", dict(num_good=1.5), r"num_good must be a positive integer, got 1.5"),
        ("sb3_maddpg/PressurePlate-linear-4p-v0", dict(sensor_range=10_000), r"sensor_range=10000 is above the limit"),
        ("sb3_maddpg/PressurePlateTimed-v0", dict(sensor_range=MAX_SENSOR_RANGE + 1), r"sensor_range=101 is above"),
        ("sb3_maddpg/PressurePlate-linear-4p-v0", dict(distance_scale=math.nan), r"distance_scale must be > 0"),
    ],
)
def test_options_above_their_limit_or_not_whole_are_refused_at_construction(env_id, options, message):
    with pytest.raises(ValueError, match=message):
        gym.make(env_id, **options)


def test_the_limits_themselves_are_accepted():
    assert gym.make("sb3_maddpg/PressurePlate-linear-4p-v0", sensor_range=MAX_SENSOR_RANGE).unwrapped is not None
    assert gym.make("sb3_maddpg/SimpleSpread-v0", N=MAX_ENTITIES).observation_space.shape[0] == MAX_ENTITIES
