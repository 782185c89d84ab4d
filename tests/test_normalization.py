"""``VecNormalize`` statistics saved and read as plain data: no unpickling unless the user opts in."""

import pickle

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_maddpg  # noqa: F401
from sb3_maddpg.common.persistence.normalization import (
    load_vec_normalize,
    plain_path,
    read_vec_normalize,
    write_vec_normalize,
)
from sb3_maddpg.common.persistence.plain import ALLOW_PICKLE_ENV_VAR, PickleRequiredError
from sb3_maddpg.zoo import cli

ENV = "sb3_maddpg/SimpleSpread-v0"
DASHED = "sb3_maddpg-SimpleSpread-v0"
SB3_LOAD = VecNormalize.__dict__["load"]


def venv(env_id: str = ENV, n_envs: int = 2) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make(env_id)] * n_envs)


def trained_statistics(steps: int = 30) -> VecNormalize:
    env = VecNormalize(venv(), norm_reward=True, clip_obs=5.0, gamma=0.9)
    env.seed(0)
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(steps):
        env.step(rng.uniform(-1, 1, (env.num_envs, *env.action_space.shape)).astype(np.float32))
    return env


@pytest.fixture
def no_unpickling(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("unpickled")

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)


def test_statistics_and_settings_round_trip_without_unpickling(tmp_path, no_unpickling):
    saved = trained_statistics()
    write_vec_normalize(saved, tmp_path / "vecnormalize.json")
    loaded = read_vec_normalize(tmp_path / "vecnormalize.json", venv(n_envs=3))
    assert (loaded.clip_obs, loaded.gamma, loaded.norm_obs, loaded.norm_reward) == (5.0, 0.9, True, True)
    for name in ("mean", "var", "count"):
        np.testing.assert_array_equal(getattr(loaded.obs_rms, name), getattr(saved.obs_rms, name))
        np.testing.assert_array_equal(getattr(loaded.ret_rms, name), getattr(saved.ret_rms, name))
    assert loaded.returns.shape == (3,) and not loaded.returns.any()  # a new env's returns start at zero
    obs = np.random.default_rng(1).normal(size=(3, *saved.observation_space.shape)).astype(np.float32)
    np.testing.assert_array_equal(loaded.normalize_obs(obs), saved.normalize_obs(obs))


def test_a_pickle_without_a_plain_form_is_read_only_with_the_opt_in(tmp_path, monkeypatch):
    monkeypatch.delenv(ALLOW_PICKLE_ENV_VAR, raising=False)
    saved = trained_statistics()
    saved.save(str(tmp_path / "vecnormalize.pkl"))
    with pytest.raises(PickleRequiredError, match=r"vecnormalize\.json.*allow_pickle=True"):
        load_vec_normalize(tmp_path / "vecnormalize.pkl", venv())
    loaded = load_vec_normalize(tmp_path / "vecnormalize.pkl", venv(), allow_pickle=True)
    np.testing.assert_array_equal(loaded.obs_rms.mean, saved.obs_rms.mean)
    write_vec_normalize(saved, plain_path(tmp_path / "vecnormalize.pkl"))
    (tmp_path / "vecnormalize.pkl").write_bytes(b"not a pickle")  # the plain form beside it wins
    loaded = load_vec_normalize(tmp_path / "vecnormalize.pkl", venv())
    np.testing.assert_array_equal(loaded.obs_rms.mean, saved.obs_rms.mean)


def test_statistics_of_another_env_are_refused_with_the_shapes(tmp_path):
    write_vec_normalize(trained_statistics(), tmp_path / "vecnormalize.json")
    with pytest.raises(ValueError, match=r"have shapes .*but this env's are"):
        read_vec_normalize(tmp_path / "vecnormalize.json", venv("sb3_maddpg/SimpleSpeakerListener-v0"))
    (tmp_path / "other.json").write_text('{"mean": [0]}')
    with pytest.raises(ValueError, match="not a VecNormalize file"):
        read_vec_normalize(tmp_path / "other.json", venv())


def test_the_command_line_writes_and_reads_the_plain_statistics(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv(ALLOW_PICKLE_ENV_VAR, raising=False)
    logs = tmp_path / "logs"
    normalize = "normalize:dict(norm_obs=True, norm_reward=False)"
    cli.main(["train", "--env", ENV, "-f", str(logs), "-n", "200", "--eval-freq", "-1", "--seed", "0",
              "-params", "learning_starts:50", "batch_size:32", normalize])  # fmt: skip
    params = logs / "maddpg" / f"{DASHED}_1" / DASHED
    assert (params / "vecnormalize.pkl").is_file()
    statistics = read_vec_normalize(params / "vecnormalize.json", venv())
    assert statistics.obs_rms.count > 200 and not statistics.norm_reward

    real_load = pickle.load
    monkeypatch.setattr(pickle, "load", lambda *a, **k: pytest.fail("enjoy unpickled vecnormalize.pkl"))
    cli.main(["enjoy", "--env", ENV, "-f", str(logs), "-n", "30", "--no-render"])
    monkeypatch.setattr(pickle, "load", real_load)
    assert "Loading running average" in capsys.readouterr().out

    (params / "vecnormalize.json").unlink()
    with pytest.raises(PickleRequiredError, match="vecnormalize.pkl"):
        cli.main(["enjoy", "--env", ENV, "-f", str(logs), "-n", "30", "--no-render"])
    cli.main(["enjoy", "--env", ENV, "-f", str(logs), "-n", "30", "--no-render", "--allow-pickle"])
    assert VecNormalize.__dict__["load"] is SB3_LOAD  # SB3's loader is back after each command
