"""info["is_success"]: at the end of each episode of the tasks whose paper defines success, nowhere else."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_maddpg.common.evaluation import RandomPolicy
from sb3_maddpg.common.vec_env import make_vec_env
from sb3_maddpg.envs import env_ids
from sb3_maddpg.envs.joint_env import success_of

#: env id -> the metric its paper calls success (None: the paper reports none)
SUCCESS_METRICS = {
    "sb3_maddpg/SimpleSpeakerListener-v0": "target_touched",
    "sb3_maddpg/SimpleAdversary-v0": "good_success",
    "sb3_maddpg/SimpleCrypto-v0": "bob_correct",
    "sb3_maddpg/PressurePlate-linear-4p-v0": "success",
    "sb3_maddpg/PressurePlate-linear-5p-v0": "success",
    "sb3_maddpg/PressurePlate-linear-6p-v0": "success",
    "sb3_maddpg/PressurePlateTimed-v0": "success",
}


def test_every_env_declares_its_success_metric_or_none():
    for env_id in env_ids():
        assert gym.make(env_id).unwrapped.success_metric == SUCCESS_METRICS.get(env_id), env_id


@pytest.mark.parametrize("env_id", [e for e in env_ids() if e.startswith("sb3_maddpg/Simple")])
def test_is_success_is_the_metric_at_the_last_step_only(env_id):
    env = gym.make(env_id, max_cycles=5)
    metric = SUCCESS_METRICS.get(env_id)
    _, info = env.reset(seed=0)
    assert "is_success" not in info
    env.action_space.seed(0)
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        done = terminated or truncated
        if not done or metric is None:
            assert "is_success" not in info
    if metric is not None:
        assert info["is_success"] is bool(info["metrics"][metric])


def test_a_successful_episode_reports_success():
    """PressurePlate ends an episode when an agent reaches the goal: is_success is True."""
    env = gym.make("sb3_maddpg/PressurePlate-linear-4p-v0")
    env.reset(seed=0)
    world = env.unwrapped.par_env.world
    (goal_y, goal_x), *_ = np.argwhere(world.goal)
    world.set_state([(4, 13), (5, 13), (5, 12), (goal_x, goal_y + 1)])  # the last agent below the goal
    up, noop = 0, 4
    _, _, terminated, _, info = env.step(np.array([noop, noop, noop, up]))
    assert terminated and info["is_success"] is True and info["metrics"]["success"] == 1.0


def test_sb3_evaluation_reports_the_success_rate():
    """SB3's evaluate_policy callback (what EvalCallback uses for eval/success_rate) sees is_success."""
    env = gym.make("sb3_maddpg/SimpleSpeakerListener-v0")
    successes, finals = [], []

    def collect(locals_, _globals):
        if locals_["done"]:
            successes.append(locals_["info"]["is_success"])
            finals.append(locals_["info"]["metrics"]["target_touched"])

    random = RandomPolicy(env.action_space, 0)

    class BatchedRandom:  # evaluate_policy passes a batch of one observation
        def predict(self, observation, state=None, episode_start=None, deterministic=False):
            return random.predict(observation)[0][None], state

    evaluate_policy(BatchedRandom(), env, n_eval_episodes=6, callback=collect, warn=False)
    assert len(successes) == 6 and successes == [bool(value) for value in finals]


def test_batched_vec_env_reports_success_where_the_batch_names_a_metric():
    venv = make_vec_env("sb3_maddpg/RoverDomain-v0", n_envs=2, seed=0, env_kwargs={"max_cycles": 3})
    assert venv.success_metric is None  # the rover paper reports no success
    venv.success_metric = "pois_observed"  # any metric: the mechanism
    venv.reset()
    for _ in range(3):
        _, _, dones, infos = venv.step(np.zeros((2, *venv.action_space.shape), np.float32))
        for done, info in zip(dones, infos, strict=True):
            assert ("is_success" in info) == bool(done)
            if done:
                assert info["is_success"] is bool(info["metrics"]["pois_observed"])
    assert dones.all()


def test_an_unknown_success_metric_is_named():
    with pytest.raises(KeyError, match="success_metric='reached', which is not among its metrics"):
        success_of({"target_distance": 0.3}, "reached")
