"""A pretrained observation autoencoder plugs into any agent's observation path and round-trips."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from sb3_maddpg import IDDPG, MADDPG
from sb3_maddpg.autoencoder import LatentEncoder, collect_observations, train_autoencoder

ROVER = "sb3_maddpg/RoverDomain-v0"
FAST = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0)


@pytest.fixture(scope="module")
def encoder_file(tmp_path_factory):
    observations = collect_observations(gym.make(ROVER), n_episodes=4, seed=0)
    result = train_autoencoder(observations, latent_dim=10, epochs=1, seed=0)
    path = tmp_path_factory.mktemp("ae") / "rover_ae.pt"
    result.autoencoder.save(path)
    return path


@pytest.mark.parametrize("algo", [MADDPG, IDDPG])
def test_frozen_encoder_round_trips_through_save_and_load(tmp_path, encoder_file, algo):
    encoder = LatentEncoder(**LatentEncoder.kwargs_from_file(encoder_file, frozen=True))
    before = {k: v.clone() for k, v in encoder.state_dict().items()}
    model = algo("MlpPolicy", ROVER, policy_kwargs=dict(observation_encoder=encoder), **FAST).learn(120)
    assert model.policy.actor.mu[0].weight.shape[1] == 10  # actors read the 10 latents, not 40 values
    for key, value in model.policy.observation_encoder.state_dict().items():
        assert th.equal(value, before[key]), "a frozen encoder must not change"
    model.save(tmp_path / "m")
    loaded = algo.load(tmp_path / "m")
    obs = np.stack([gym.make(ROVER).reset(seed=s)[0] for s in range(4)])
    assert np.array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])


def test_fine_tuned_encoder_changes(encoder_file):
    encoder = LatentEncoder(**LatentEncoder.kwargs_from_file(encoder_file, frozen=False))
    before = {k: v.clone() for k, v in encoder.state_dict().items()}
    policy_kwargs = dict(observation_encoder=encoder, train_encoder=True)
    model = MADDPG("MlpPolicy", ROVER, policy_kwargs=policy_kwargs, **FAST).learn(120)
    after = model.policy.observation_encoder.state_dict()
    assert any(not th.equal(after[k], before[k]) for k in before)
