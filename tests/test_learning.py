"""Learning is shown, not assumed: seeded runs that must beat a reference by a margin.

Each test trains for about a CPU minute (``-m "not slow"`` skips them locally; CI runs them).
"""

import gymnasium as gym
import pytest
from conftest import SPEAKER_LISTENER

from sb3_maddpg import MADDPG
from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents

EVAL_EPISODES = 100


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_maddpg_learns_cooperative_communication(seed):
    """Speaker-listener, continuous actions, 800 episodes: the listener gets much closer than at random."""
    env = gym.make(SPEAKER_LISTENER)
    model = MADDPG("MlpPolicy", env, train_freq=4, batch_size=256, learning_starts=1000, seed=seed)
    model.learn(20_000)
    trained = evaluate_agents(model, env, EVAL_EPISODES, seed=10_000).summary()
    random = evaluate_agents(RandomPolicy(env.action_space, seed), env, EVAL_EPISODES, seed=10_000).summary()
    # Random policies end 1.16 from the target on average; require a third closer and a higher return.
    assert trained["target_distance"] < 0.67 * random["target_distance"], (trained, random)
    assert trained["return"] > 0.6 * random["return"], (trained, random)  # returns are negative


@pytest.mark.slow
def test_maddpg_learns_with_discrete_actions():
    """The same task with Gumbel-softmax (straight-through) beats random as well."""
    env = gym.make(SPEAKER_LISTENER, continuous_actions=False)
    model = MADDPG(
        "MlpPolicy",
        env,
        train_freq=4,
        batch_size=256,
        learning_starts=1000,
        gumbel_estimator="straight_through",
        gumbel_temperature=0.7,
        seed=0,
    )
    model.learn(20_000)
    trained = evaluate_agents(model, env, EVAL_EPISODES, seed=10_000).summary()
    random = evaluate_agents(RandomPolicy(env.action_space, 0), env, EVAL_EPISODES, seed=10_000).summary()
    assert trained["target_distance"] < 0.75 * random["target_distance"], (trained, random)
