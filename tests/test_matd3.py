"""MATD3: MADDPG with MATD3's defaults (twin critics, target policy smoothing, delayed actor updates)."""

import json
import zipfile

import gymnasium as gym
import optuna
import pytest
import torch as th
import yaml
from conftest import SPEAKER_LISTENER, SPREAD

from sb3_maddpg import MADDPG, MATD3
from sb3_maddpg.common.evaluation import RandomPolicy, evaluate_agents
from sb3_maddpg.maddpg import MADDPGPolicy
from sb3_maddpg.zoo import registration, samplers

FAST = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0)
MATD3_DEFAULTS = dict(target_policy_noise=0.2, target_noise_clip=0.5, policy_delay=2)


def test_defaults_are_the_papers_remedies():
    model = MATD3("MlpPolicy", SPREAD, **FAST)
    assert isinstance(model.policy, MADDPGPolicy) and model.policy.n_critics == 2
    assert {name: getattr(model, name) for name in MATD3_DEFAULTS} == MATD3_DEFAULTS
    assert model.policy.critic.qf[0].weight.shape[0] == 2 * 3  # two critics for each of the 3 agents


def test_every_default_can_be_overridden():
    model = MATD3("MlpPolicy", SPREAD, policy_kwargs=dict(n_critics=3), policy_delay=1, target_policy_noise=0.0, **FAST)
    assert (model.policy.n_critics, model.policy_delay, model.target_policy_noise) == (3, 1, 0.0)


def test_matd3_is_maddpg_with_those_defaults_bit_for_bit():
    matd3 = MATD3("MlpPolicy", SPREAD, **FAST).learn(300)
    maddpg = MADDPG("MlpPolicy", SPREAD, policy_kwargs=dict(n_critics=2), **MATD3_DEFAULTS, **FAST).learn(300)
    for (key, value), other in zip(matd3.policy.state_dict().items(), maddpg.policy.state_dict().values(), strict=True):
        assert th.equal(value, other), key


def test_save_and_load_keep_the_class_and_the_defaults(tmp_path):
    model = MATD3("MlpPolicy", SPREAD, **FAST).learn(100)
    model.save(tmp_path / "matd3.zip")
    loaded = MATD3.load(tmp_path / "matd3.zip", env=gym.make(SPREAD))
    assert isinstance(loaded.policy, MADDPGPolicy) and loaded.policy.n_critics == 2
    assert {name: getattr(loaded, name) for name in MATD3_DEFAULTS} == MATD3_DEFAULTS
    loaded.learn(60)


def test_files_saved_with_the_former_matd3_policy_class_load(tmp_path):
    """Earlier versions saved MATD3's policy as MATD3Policy (whose default n_critics=2 was not in policy_kwargs)."""
    model = MATD3("MlpPolicy", SPREAD, **FAST).learn(100)
    model.save(tmp_path / "new.zip")
    with zipfile.ZipFile(tmp_path / "new.zip") as new, zipfile.ZipFile(tmp_path / "old.zip", "w") as old:
        for name in new.namelist():
            content = new.read(name)
            if name == "sb3_maddpg_plain.json":
                plain = json.loads(content)
                plain["plain"]["policy_class"]["class"] = "sb3_maddpg.matd3.policies:MATD3Policy"
                kwargs = plain["plain"]["policy_kwargs"]
                kwargs["items"] = [item for item in kwargs["items"] if item[0] != "n_critics"]
                content = json.dumps(plain).encode()
            old.writestr(name, content)
    loaded = MATD3.load(tmp_path / "old.zip", env=gym.make(SPREAD))
    assert type(loaded.policy) is MADDPGPolicy and loaded.policy.n_critics == 2
    for name, value in model.policy.state_dict().items():
        assert th.equal(loaded.policy.state_dict()[name], value), name


def test_zoo_knows_matd3():
    registration.register()
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.utils

    assert rl_zoo3.utils.ALGOS["matd3"].algo_class is MATD3
    assert rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["matd3"] is samplers.sample_matd3_params
    assert registration.hyperparams_file("matd3").name == "matd3.yml"


def test_yaml_mirrors_maddpgs_with_matd3s_defaults_left_out():
    matd3, maddpg = (yaml.safe_load(registration.hyperparams_file(algo).read_text()) for algo in ("matd3", "maddpg"))
    assert set(matd3) == set(maddpg)
    delayed = [entry for entry in maddpg.values() if "policy_delay" in entry]  # the batched MPE entries
    assert len(delayed) == 6 and all(entry.pop("policy_delay") == MATD3_DEFAULTS["policy_delay"] for entry in delayed)
    listener = maddpg["sb3_maddpg/SimpleSpeakerListener-v0"]
    assert "n_critics" not in listener["policy_kwargs"]  # MADDPG's entry: one critic; MATD3's: its twins
    assert matd3 == maddpg


def test_sampler_adds_the_delay_and_the_smoothing_noise_for_continuous_actions_only():
    common = dict(learning_rate=1e-3, one_minus_gamma=0.01, tau=0.01, batch_size_pow=7, net_arch="small", train_freq=4)
    continuous = dict(common, exploration_noise=0.2, policy_delay=3, target_policy_noise=0.3)
    sampled = samplers.sample_matd3_params(optuna.trial.FixedTrial(continuous), 3, 1, {})
    assert sampled["policy_delay"] == 3 and sampled["target_policy_noise"] == 0.3 and sampled["batch_size"] == 128
    discrete = dict(common, gumbel_estimator="soft", gumbel_temperature=1.0, policy_delay=2)
    sampled = samplers.sample_matd3_params(optuna.trial.FixedTrial(discrete), 0, 1, {})
    assert sampled["policy_delay"] == 2 and "target_policy_noise" not in sampled


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_matd3_learns_cooperative_communication(seed):
    """Speaker-listener, continuous actions, 800 episodes (MADDPG's learning test's settings): the
    listener ends much closer to the target than at random."""
    env = gym.make(SPEAKER_LISTENER)
    model = MATD3("MlpPolicy", env, train_freq=4, batch_size=256, learning_starts=1000, seed=seed)
    model.learn(20_000)
    trained = evaluate_agents(model, env, 100, seed=10_000).summary()
    random = evaluate_agents(RandomPolicy(env.action_space, seed), env, 100, seed=10_000).summary()
    assert trained["target_distance"] < 0.67 * random["target_distance"], (trained, random)
    assert trained["return"] > 0.6 * random["return"], (trained, random)  # returns are negative
