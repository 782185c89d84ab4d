"""Env options whose memory or time would explode are refused above a documented limit, and counts that
are not whole numbers are refused (envs/mpe/_base.py, envs/pressureplate/sensors.py, envs/drawing, envs/rover/limits.py,
envs/rendering.py)."""

import math
import pathlib

import gymnasium as gym
import numpy as np
import pytest
import yaml

import sb3_maddpg
from sb3_maddpg.envs.drawing import image_drawing_v0
from sb3_maddpg.envs.drawing.digits import MAX_UPSCALED_SIDE
from sb3_maddpg.envs.drawing.sensors import MAX_AGENTS
from sb3_maddpg.envs.mpe._base import MAX_ENTITIES
from sb3_maddpg.envs.pressureplate.sensors import MAX_SENSOR_RANGE
from sb3_maddpg.envs.rendering import MAX_RENDER_SIZE
from sb3_maddpg.envs.rover import limits
from sb3_maddpg.envs.rover.rover_domain_v0 import batched_env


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
        (
            "sb3_maddpg/ImageTracing-v0",
            dict(n_agents=10_000),
            r"n_agents=10000 is above the limit of 1,000 \(each step",
        ),
        ("sb3_maddpg/ImageFilling-v0", dict(n_agents=math.inf), r"n_agents must be a positive integer, got inf"),
        ("sb3_maddpg/ImageTracing-v0", dict(n_agents=1.5), r"n_agents must be a positive integer, got 1.5"),
        (
            "sb3_maddpg/ImageTracing-v0",
            dict(upscale=10_000),
            r"upscale=10000 makes a (28x28|8x8) image .* limit of 4096",
        ),
        ("sb3_maddpg/ImageTracing-v0", dict(upscale=math.inf), r"upscale must be a positive integer, got inf"),
        ("sb3_maddpg/ImageFilling-v0", dict(render_size=10**5), r"render_size=100000 is above the limit of 4,096"),
        ("sb3_maddpg/RoverDomain-v0", dict(n_rovers=1000), r"n_rovers=1000 is above the limit of 100 \(the sensors"),
        ("sb3_maddpg/RoverDomain-v0", dict(n_pois=10**6), r"n_pois=1000000 is above the limit of 1,000"),
        ("sb3_maddpg/RoverDomain-v0", dict(n_pois=math.inf), r"n_pois must be a positive integer, got inf"),
        ("sb3_maddpg/RoverDomain-v0", dict(n_sectors=10**5), r"n_sectors=100000 is above the limit of 360"),
        ("sb3_maddpg/RoverDomain-v0", dict(n_sectors=1.5), r"n_sectors must be a positive integer, got 1.5"),
        ("sb3_maddpg/RoverDomain-v0", dict(render_size=10**5), r"render_size=100000 is above the limit of 4,096"),
        (
            "sb3_maddpg/RoverDomain-v0",
            dict(n_rovers=100, n_pois=1000, reward="dpp"),
            r"reward='dpp' with n_rovers=100, n_pois=1000, coupling=2 scores 155 MiB .* above the limit of 64 MiB",
        ),
        (
            "sb3_maddpg/RoverDomain-v0",
            dict(n_rovers=100, n_pois=1000, coupling=100, reward="difference"),
            r"scores 77 MiB of team distances a step",
        ),
    ],
)
def test_options_above_their_limit_or_not_whole_are_refused_at_construction(env_id, options, message):
    with pytest.raises(ValueError, match=message):
        gym.make(env_id, **options)


def test_the_limits_themselves_are_accepted():
    assert gym.make("sb3_maddpg/PressurePlate-linear-4p-v0", sensor_range=MAX_SENSOR_RANGE).unwrapped is not None
    assert gym.make("sb3_maddpg/SimpleSpread-v0", N=MAX_ENTITIES).observation_space.shape[0] == MAX_ENTITIES


def test_the_drawing_and_rover_limits_themselves_are_accepted():
    assert gym.make("sb3_maddpg/ImageTracing-v0", n_agents=MAX_AGENTS).observation_space.shape[0] == MAX_AGENTS
    side = max(image_drawing_v0.parallel_env().images.shape[1:])
    image_drawing_v0.parallel_env(upscale=MAX_UPSCALED_SIDE // side, render_size=MAX_RENDER_SIZE)
    rover = gym.make("sb3_maddpg/RoverDomain-v0", n_rovers=limits.MAX_ROVERS, n_sectors=limits.MAX_SECTORS)
    assert rover.observation_space.shape == (limits.MAX_ROVERS, 2 * limits.MAX_SECTORS + 4)
    gym.make("sb3_maddpg/RoverDomain-v0", n_rovers=limits.MAX_ROVERS, n_pois=limits.MAX_POIS)  # the global reward
    gym.make("sb3_maddpg/RoverDomain-v0", n_rovers=limits.MAX_ROVERS, n_pois=100, reward="dpp")


def test_a_user_image_upscaled_above_the_limit_is_refused_at_construction_and_at_reset():
    square = np.zeros((100, 100), np.uint8)
    square[30:70, 30:70] = 255
    with pytest.raises(ValueError, match=r"upscale=50 makes a 100x100 image 5000x5000 pixels, above the limit"):
        image_drawing_v0.parallel_env(images=square, upscale=50)
    env = image_drawing_v0.parallel_env(upscale=100)  # 28 x 100 or 8 x 100 pixels: within the limit
    with pytest.raises(ValueError, match=r"upscale=100 makes a 100x100 image 10000x10000 pixels"):
        env.reset(seed=0, options={"image": square})


def test_the_batched_rover_bounds_its_worlds_and_their_scores_together():
    with pytest.raises(ValueError, match=r"n_envs=5000 is above the limit of 4,096 \(each world"):
        batched_env(n_envs=limits.MAX_WORLDS + 904)
    with pytest.raises(ValueError, match=r"n_envs=8 scores 124 MiB of team distances a step"):
        batched_env(n_envs=8, n_rovers=100, n_pois=100, reward="dpp")  # each world alone: 15 MiB
    assert limits.counterfactual_bytes(4, 10, 2, "dpp") == 8 * (1 + 4 + 4) * 5 * 10  # the defaults, with D++


HYPERPARAMS = sorted((pathlib.Path(sb3_maddpg.__file__).parent / "zoo" / "hyperparams").glob("*.yml"))


@pytest.mark.parametrize("path", HYPERPARAMS, ids=lambda path: path.name)
def test_the_yaml_entries_of_the_bounded_envs_are_within_the_limits(path):
    entries = yaml.safe_load(path.read_text())
    bounded = [env_id for env_id in entries if "Image" in env_id or "Rover" in env_id]
    assert bounded
    for env_id in bounded:
        gym.make(env_id, **(entries[env_id].get("env_kwargs") or {}))
