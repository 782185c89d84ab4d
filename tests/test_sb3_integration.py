"""The SB3 machinery works unchanged: VecEnvs, callbacks, evaluation, saving, VecNormalize, logging."""

import os

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from conftest import SPEAKER_LISTENER, SPREAD
from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize

from sb3_maddpg import IDDPG, MADDPG

FAST = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0)


@pytest.mark.parametrize("vec_env_cls", [None, SubprocVecEnv], ids=["dummy", "subproc"])
def test_learn_with_several_envs(vec_env_cls):
    venv = make_vec_env(SPREAD, n_envs=2, seed=0, vec_env_cls=vec_env_cls)
    model = MADDPG("MlpPolicy", venv, **FAST).learn(200)
    assert model.num_timesteps == 200 and model.replay_buffer.n_envs == 2
    assert model.replay_buffer.agent_rewards[: model.replay_buffer.pos].any()
    venv.close()


def test_eval_and_checkpoint_callbacks_and_progress_bar(tmp_path):
    eval_cb = EvalCallback(gym.make(SPREAD), eval_freq=100, n_eval_episodes=2, log_path=str(tmp_path / "eval"))
    ckpt_cb = CheckpointCallback(100, str(tmp_path / "ckpt"), name_prefix="m", save_replay_buffer=True)
    MADDPG("MlpPolicy", SPREAD, **FAST).learn(200, callback=[eval_cb, ckpt_cb], progress_bar=True)
    assert (tmp_path / "eval" / "evaluations.npz").exists()
    files = sorted(os.listdir(tmp_path / "ckpt"))
    assert "m_200_steps.zip" in files and "m_replay_buffer_200_steps.pkl" in files
    assert not [f for f in files if f.endswith(".tmp")]  # atomic writes leave nothing behind
    loaded = MADDPG.load(tmp_path / "ckpt" / "m_200_steps.zip")
    loaded.load_replay_buffer(tmp_path / "ckpt" / "m_replay_buffer_200_steps.pkl")
    assert loaded.replay_buffer.size() == 199  # SB3 calls the callback before storing step 200


def test_evaluate_policy():
    model = MADDPG("MlpPolicy", SPEAKER_LISTENER, **FAST)
    mean, std = evaluate_policy(model, gym.make(SPEAKER_LISTENER), n_eval_episodes=3)
    assert np.isfinite(mean) and mean < 0


@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_save_load_round_trip(tmp_path, algo, continuous):
    env = gym.make(SPEAKER_LISTENER, continuous_actions=continuous)
    model = algo("MlpPolicy", env, **FAST).learn(150)
    model.save(tmp_path / "model")
    obs = np.stack([env.reset(seed=s)[0] for s in range(5)])
    for loaded in (algo.load(tmp_path / "model", env=env), algo.load(tmp_path / "model")):  # with and without env
        assert np.array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
        for name, tensor in model.policy.state_dict().items():
            assert th.equal(tensor, loaded.policy.state_dict()[name]), name  # targets included
        saved_adam = model.actor.optimizer.state_dict()["state"][0]["exp_avg"]
        assert th.equal(loaded.actor.optimizer.state_dict()["state"][0]["exp_avg"], saved_adam)
        assert loaded.agent_spec == model.agent_spec


def test_loading_to_predict_allocates_no_full_replay_buffer(tmp_path):
    MADDPG("MlpPolicy", SPREAD, **FAST).save(tmp_path / "m")
    predict_only = MADDPG.load(tmp_path / "m")
    assert predict_only.replay_buffer is None  # made once, when the model is given an env to train on
    predict_only.set_env(gym.make(SPREAD))
    predict_only.learn(60)
    assert predict_only.replay_buffer.buffer_size == 2000 and predict_only.replay_buffer.size() == 60
    assert MADDPG.load(tmp_path / "m", env=gym.make(SPREAD)).replay_buffer.buffer_size == 2000


def test_resume_training_after_load(tmp_path):
    model = MADDPG("MlpPolicy", SPREAD, **FAST).learn(120)
    model.save(tmp_path / "m")
    model.save_replay_buffer(tmp_path / "buffer")
    resumed = MADDPG.load(tmp_path / "m", env=gym.make(SPREAD))
    resumed.load_replay_buffer(tmp_path / "buffer")
    updates = resumed._n_updates
    resumed.learn(100, reset_num_timesteps=False)
    assert resumed.num_timesteps == 220 and resumed._n_updates == updates + 100


def test_vecnormalize():
    venv = VecNormalize(make_vec_env(SPREAD, n_envs=2, seed=0), norm_obs=True, norm_reward=True)
    model = MADDPG("MlpPolicy", venv, **FAST).learn(150)
    assert venv.obs_rms.mean.shape == (3, 18) and venv.obs_rms.count > 100
    # The buffer keeps raw observations; samples are normalised on the way out.
    raw = model.replay_buffer.observations[:100]
    assert np.abs(raw).max() > 1.0


def test_tensorboard_scalars_per_agent(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    model = MADDPG("MlpPolicy", SPREAD, tensorboard_log=str(tmp_path), **FAST)
    model.learn(300, log_interval=2)
    run_dir = next((tmp_path).iterdir())
    acc = EventAccumulator(str(run_dir))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    for name in ("agent_0", "agent_1", "agent_2"):
        assert f"train/critic_loss/{name}" in tags and f"train/actor_loss/{name}" in tags
        assert f"rollout/ep_rew_mean/{name}" in tags
    assert "rollout/collisions" in tags or any(t.startswith("rollout/") and "distance" in t for t in tags)
