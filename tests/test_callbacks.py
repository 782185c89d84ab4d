"""MetricsEvalCallback: the learning curve and the best checkpoint."""

import gymnasium as gym
import numpy as np
import pytest
from conftest import SPEAKER_LISTENER

from sb3_maddpg import MADDPG
from sb3_maddpg.common.callbacks import MetricsEvalCallback
from sb3_maddpg.common.evaluation import evaluate_agents

FAST = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0)


def make_env() -> gym.Env:
    return gym.make(SPEAKER_LISTENER)


def test_keeps_the_checkpoint_with_the_best_metric(tmp_path):
    path = tmp_path / "best.zip"
    callback = MetricsEvalCallback(
        make_env, eval_freq=100, n_episodes=3, best_model_save_path=path, best_metric="target_distance", minimize=True
    )
    model = MADDPG("MlpPolicy", make_env(), **FAST).learn(600, callback=callback)
    distances = [row["target_distance"] for row in callback.history]
    assert len(distances) == 7 and len(set(distances)) > 1
    assert callback.best is callback.history[int(np.argmin(distances))]
    # The saved model is the one evaluated then: it scores the same on the same episodes.
    saved = evaluate_agents(MADDPG.load(path), make_env(), 3, seed=callback.seed).summary()
    assert saved["target_distance"] == pytest.approx(callback.best["target_distance"])
    if callback.best is not callback.history[-1]:
        final = evaluate_agents(model, make_env(), 3, seed=callback.seed).summary()
        assert final["target_distance"] != pytest.approx(saved["target_distance"])


def test_saves_nothing_without_a_path_and_names_an_unknown_metric(tmp_path):
    callback = MetricsEvalCallback(make_env, eval_freq=100, n_episodes=1)
    MADDPG("MlpPolicy", make_env(), **FAST).learn(100, callback=callback)
    assert callback.best is None and len(callback.history) == 2
    wrong = MetricsEvalCallback(
        make_env, eval_freq=100, n_episodes=1, best_model_save_path=tmp_path / "b.zip", best_metric="reach"
    )
    with pytest.raises(KeyError, match="best_metric='reach' is not among"):
        MADDPG("MlpPolicy", make_env(), **FAST).learn(100, callback=wrong)


def test_is_an_eval_callback_writing_the_task_metrics_beside_the_returns(tmp_path):
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.logger import configure

    callback = MetricsEvalCallback(
        SPEAKER_LISTENER, eval_freq=50, n_eval_episodes=3, log_path=tmp_path, best_model_save_path=tmp_path,
        best_metric="target_touched", evaluate_at_start=False,
    )  # fmt: skip
    assert isinstance(callback, EvalCallback)
    model = MADDPG("MlpPolicy", make_env(), **FAST)
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    model.learn(100, callback=callback)
    log = np.load(tmp_path / "evaluations.npz")
    assert list(log["timesteps"]) == [50, 100] and log["results"].shape == (2, 3)
    for key in ("target_touched", "target_distance", "successes"):
        assert log[key].shape == (2, 3), key
    np.testing.assert_array_equal(log["successes"], log["target_touched"] == 1.0)  # is_success is the metric
    assert [row["target_distance"] for row in callback.history] == pytest.approx(log["target_distance"].mean(axis=1))
    assert (tmp_path / "best_model.zip").is_file()  # a folder, as EvalCallback's
    columns = (tmp_path / "log" / "progress.csv").read_text().splitlines()[0].split(",")
    assert {"eval/mean_reward", "eval/success_rate", "eval/target_touched", "eval/target_distance"} <= set(columns)


def test_yaml_callback_entry_gives_the_env_by_id():
    """rl-zoo3 passes a ``callback:`` entry's keywords as the YAML wrote them."""
    from rl_zoo3.utils import get_callback_list

    kwargs = {"eval_env": SPEAKER_LISTENER, "env_kwargs": {"max_cycles": 5}, "eval_freq": 50, "n_eval_episodes": 2}
    entry = {"sb3_maddpg.common.callbacks.MetricsEvalCallback": kwargs}
    (callback,) = get_callback_list({"callback": [entry]})
    assert isinstance(callback, MetricsEvalCallback) and callback.n_eval_episodes == 2
    MADDPG("MlpPolicy", make_env(), **FAST).learn(50, callback=callback)
    assert [row["timesteps"] for row in callback.history] == [0, 50]
    with pytest.raises(TypeError, match="eval_env must be an env id"):
        MetricsEvalCallback(42)


def test_syncs_vec_normalize_statistics_into_the_env_it_builds():
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    train_env = VecNormalize(DummyVecEnv([make_env]))
    callback = MetricsEvalCallback(make_env, eval_freq=50, n_eval_episodes=1)
    MADDPG("MlpPolicy", train_env, **FAST).learn(100, callback=callback)
    assert isinstance(callback.eval_env, VecNormalize) and not callback.eval_env.training
    np.testing.assert_array_equal(callback.eval_env.obs_rms.mean, train_env.obs_rms.mean)
    assert callback.eval_env.obs_rms is not train_env.obs_rms  # a copy, as SB3's sync makes
    # The returns stay raw (the Monitor sits inside the normalization): the same scale as without it.
    assert -200 < callback.history[-1]["return"] < 0
