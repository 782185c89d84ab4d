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
