"""BatchedVecEnv: a batched env gives SB3 what JointEnv behind Monitor and DummyVecEnv gives."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SPREAD
from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import load_results
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_maddpg import IDDPG, MADDPG, make_vec_env
from sb3_maddpg.common.vec_env import BatchedVecEnv
from sb3_maddpg.envs.rover.rover_domain_v0 import batched_env

ROVER = "sb3_maddpg/RoverDomain-v0"
SMALL = dict(learning_starts=100, batch_size=32, buffer_size=5000, policy_kwargs=dict(net_arch=[32, 32]))


@pytest.mark.parametrize("team_reward", ["mean", "sum"])
@pytest.mark.parametrize("reward", ["global", "difference"])
def test_steps_like_dummy_vec_env(team_reward, reward):
    kwargs = {"reward": reward, "max_cycles": 20}
    batched = make_vec_env(ROVER, n_envs=3, seed=5, env_kwargs=kwargs, team_reward=team_reward)
    dummy = sb3_make_vec_env(ROVER, n_envs=3, seed=5, env_kwargs={**kwargs, "team_reward": team_reward})
    assert isinstance(batched, BatchedVecEnv) and isinstance(dummy, DummyVecEnv)
    assert batched.observation_space == dummy.observation_space and batched.action_space == dummy.action_space
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    assert batched.reset_infos[0].keys() == dummy.reset_infos[0].keys()
    rng = np.random.default_rng(0)
    for _ in range(45):
        actions = rng.uniform(-1, 1, (3, *batched.action_space.shape)).astype(np.float32)
        obs, team, dones, infos = batched.step(actions)
        obs_d, team_d, dones_d, infos_d = dummy.step(actions)
        np.testing.assert_array_equal(obs, obs_d)
        np.testing.assert_allclose(team, team_d, rtol=1e-6, atol=1e-7)
        np.testing.assert_array_equal(dones, dones_d)
        for info, info_d in zip(infos, infos_d, strict=True):
            assert info.keys() == info_d.keys()
            for key, expected in info_d.items():
                if key == "episode":
                    assert info[key]["l"] == expected["l"]
                    assert info[key]["r"] == pytest.approx(expected["r"], abs=1e-5)
                elif key == "metrics":
                    assert info[key] == expected
                else:
                    np.testing.assert_allclose(np.asarray(info[key], float), np.asarray(expected, float), atol=1e-6)
        if dones.any():
            for i in np.flatnonzero(dones):  # the new episode's reset info, as DummyVecEnv keeps it
                assert batched.reset_infos[i]["metrics"] == dummy.reset_infos[i]["metrics"]
                np.testing.assert_array_equal(batched.reset_infos[i]["state"], dummy.reset_infos[i]["state"])
    assert dones.sum() == 0 and batched.get_attr("agent_spec")[0] == dummy.get_attr("agent_spec")[0]


def test_maddpg_and_iddpg_train_save_and_evaluate(tmp_path):
    venv = VecNormalize(make_vec_env(ROVER, n_envs=4, seed=0))
    for algo in (MADDPG, IDDPG):
        model = algo("MlpPolicy", venv, seed=0, **SMALL).learn(600)
        assert model.replay_buffer.n_envs == 4 and model.replay_buffer.agent_rewards.shape[1:] == (4, 4)
        model.save(tmp_path / "model")
        loaded = algo.load(tmp_path / "model", env=venv)
        obs = venv.reset()
        np.testing.assert_array_equal(
            model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
        )
        mean, _ = evaluate_policy(model, venv, n_eval_episodes=4, warn=False)
        assert np.isfinite(mean)


def test_same_seed_same_model():
    def train() -> list[th.Tensor]:
        model = MADDPG("MlpPolicy", make_vec_env(ROVER, n_envs=2, seed=1), seed=3, **SMALL).learn(400)
        return [p.detach().clone() for p in model.policy.parameters()]

    for first, second in zip(train(), train(), strict=True):
        assert th.equal(first, second)


def test_mpe_ids_get_the_batched_form():
    venv = make_vec_env(SPREAD, n_envs=64, seed=0)
    assert isinstance(venv, BatchedVecEnv) and venv.num_envs == 64
    assert venv.reset().shape == (64, *venv.observation_space.shape)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"env_kwargs": {"num_agent_neighbors": 1}},  # an mpe2 option the batch does not implement
        {"wrapper_class": gym.wrappers.RecordEpisodeStatistics},
        {"vec_env_cls": DummyVecEnv, "env_kwargs": {"curriculum": True}},
    ],
)
def test_what_the_batch_cannot_do_falls_back_to_sb3_make_vec_env(kwargs):
    venv = make_vec_env(SPREAD, n_envs=2, seed=0, **kwargs)
    assert isinstance(venv, DummyVecEnv) and venv.num_envs == 2


def test_monitor_csv_and_info_keywords(tmp_path):
    venv = make_vec_env(
        SPREAD, n_envs=3, seed=0, monitor_dir=str(tmp_path), monitor_kwargs={"info_keywords": ("metrics",)}
    )
    venv.reset()
    for _ in range(50):  # two 25-step episodes per world
        _, _, dones, infos = venv.step(np.full((3, *venv.action_space.shape), 0.5, dtype=np.float32))
    assert dones.all() and "metrics" in infos[0]["episode"]
    venv.close()
    results = load_results(str(tmp_path))
    assert len(results) == 6 and set(results["l"]) == {25} and "metrics" in results.columns
    assert (results["t"] >= 0).all()


def test_bad_team_reward_is_explained():
    with pytest.raises(ValueError, match="team_reward must be one of"):
        BatchedVecEnv(batched_env(2), team_reward="max")


def test_zoo_train_with_n_envs_uses_the_batch_and_writes_monitor_csv(tmp_path, monkeypatch):
    from sb3_maddpg.common import vec_env as vec_env_module
    from sb3_maddpg.zoo import cli

    made = []
    original = vec_env_module.make_vec_env

    def spy(*args, **kwargs):
        made.append(original(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(vec_env_module, "make_vec_env", spy)
    params = ["n_envs:16", "learning_starts:50", "batch_size:32", "buffer_size:2000", "train_freq:6"]
    cli.main(["train", "--algo", "maddpg", "--env", SPREAD, "-f", str(tmp_path), "-n", "800", "--seed", "0",
              "--eval-freq", "-1", "-params", *params])  # fmt: skip
    assert made and isinstance(made[0], BatchedVecEnv) and made[0].num_envs == 16
    (run,) = (tmp_path / "maddpg").glob("sb3_maddpg-SimpleSpread-v0_*")
    results = load_results(str(run))
    assert len(results) == 16 * 2 and set(results["l"]) == {25}


def test_zoo_evaluates_a_batched_run_on_one_batched_world_so_eval_callback_does_not_warn(tmp_path, monkeypatch):
    from sb3_maddpg.common import vec_env as vec_env_module
    from sb3_maddpg.zoo import cli

    made = []
    original = vec_env_module.make_vec_env

    def spy(*args, **kwargs):
        made.append(original(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(vec_env_module, "make_vec_env", spy)
    params = ["n_envs:4", "learning_starts:50", "batch_size:32", "buffer_size:2000"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cli.main(["train", "--algo", "maddpg", "--env", SPREAD, "-f", str(tmp_path), "-n", "400", "--seed", "0",
                  "--eval-freq", "200", "--eval-episodes", "1", "-params", *params])  # fmt: skip
    assert sorted(venv.num_envs for venv in made) == [1, 4] and all(isinstance(venv, BatchedVecEnv) for venv in made)
    assert not [w for w in caught if "not of the same type" in str(w.message)]


def test_noise_drawn_in_one_call_trains_bit_for_bit_as_sb3s_per_env_noise():
    from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise

    from sb3_maddpg.common.noise import BatchedNormalActionNoise

    def train(per_env: bool) -> tuple[list[th.Tensor], type]:
        venv = make_vec_env(SPREAD, n_envs=4, seed=2)
        shape = venv.action_space.shape
        noise = NormalActionNoise(np.zeros(shape, np.float32), 0.1 * np.ones(shape, np.float32))
        model = MADDPG("MlpPolicy", venv, seed=3, action_noise=VectorizedActionNoise(noise, 4) if per_env else noise,
                       train_freq=2, **SMALL).learn(400)  # fmt: skip
        return [p.detach().clone() for p in model.policy.parameters()], type(model.action_noise)

    batched, batched_type = train(per_env=False)
    sb3, sb3_type = train(per_env=True)
    assert batched_type is BatchedNormalActionNoise and sb3_type is VectorizedActionNoise
    for first, second in zip(batched, sb3, strict=True):
        assert th.equal(first, second)
