"""The observation autoencoder (sb3_maddpg.autoencoder): data, shapes, training, save/load, encoder."""

from __future__ import annotations

import inspect
import pickle

import gymnasium
import numpy as np
import pytest
import torch as th
from torch import nn

import sb3_maddpg.envs  # noqa: F401  (registers the ids)
from sb3_maddpg.autoencoder import LatentEncoder, ObservationAutoencoder
from sb3_maddpg.autoencoder.training import (
    collect_observations,
    deduplicate,
    evaluate_autoencoder,
    split_observations,
    train_autoencoder,
)
from sb3_maddpg.envs.rover.rover_domain_v0 import parallel_env


def small_rover_env(**kwargs):
    return parallel_env(max_cycles=5, **kwargs)


def linear_sizes(module: nn.Module) -> list[tuple[int, int]]:
    return [(layer.in_features, layer.out_features) for layer in module.modules() if isinstance(layer, nn.Linear)]


# -- data -----------------------------------------------------------------------------------------
def test_collect_observations_stacks_every_agent_every_step():
    rows = collect_observations(small_rover_env(), n_episodes=3, seed=0)
    assert rows.shape == (3 * 4 * 6, 40) and rows.dtype == np.float32  # reset + 5 steps, 4 rovers
    again = collect_observations(small_rover_env(), n_episodes=3, seed=0)
    np.testing.assert_array_equal(rows, again)
    other = collect_observations(small_rover_env(), n_episodes=3, seed=1)
    assert not np.array_equal(rows, other)
    # A gymnasium-made joint env is unwrapped to its parallel env; agents can be picked.
    joint = gymnasium.make("sb3_maddpg/RoverDomain-v0", max_cycles=5)
    picked = collect_observations(joint, n_episodes=2, seed=0, agents=["rover_1"], max_steps=3)
    assert picked.shape == (2 * 4, 40)


def test_collect_observations_with_a_policy_and_bad_input():
    def east(agent, observation, rng):
        return np.array([1.0, 0.0])

    rows = collect_observations(small_rover_env(rover_spawn="uniform"), n_episodes=1, seed=0, policy=east)
    east_walls = rows[:, 36].reshape(6, 4)  # east-wall distance falls by one per step (until the wall)
    visible = (east_walls[:-1] > 1) & (east_walls[1:] >= 0)
    np.testing.assert_allclose((east_walls[:-1] - east_walls[1:])[visible], 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="Unknown agents"):
        collect_observations(small_rover_env(), 1, agents=["rover_9"])
    with pytest.raises(TypeError, match="needs a PettingZoo ParallelEnv"):
        collect_observations(object(), 1)


def test_deduplicate_keeps_first_occurrences_in_order():
    rows = np.array([[3, 0], [1, 1], [3, 0], [2, 2], [1, 1]], dtype=np.float32)
    assert deduplicate(rows).tolist() == [[3, 0], [1, 1], [2, 2]]


def test_split_is_80_20_disjoint_and_complete():
    rows = np.arange(100, dtype=np.float32).reshape(50, 2)
    train, test = split_observations(rows, 0.2, seed=0)
    assert (len(train), len(test)) == (40, 10)
    merged = np.concatenate((train, test))
    assert sorted(merged[:, 0].tolist()) == rows[:, 0].tolist()
    assert not np.array_equal(train, rows[:40])  # shuffled
    np.testing.assert_array_equal(split_observations(rows, 0.2, seed=0)[1], test)
    with pytest.raises(ValueError, match="at least 2"):
        split_observations(rows[:1])


# -- networks ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("latent_dim", [5, 10, 20])
def test_architecture_and_shapes(latent_dim):
    model = ObservationAutoencoder(40, latent_dim)
    assert linear_sizes(model.encoder) == [(40, 1024), (1024, 256), (256, 64), (64, 32), (32, latent_dim)]
    assert linear_sizes(model.decoder) == [(latent_dim, 32), (32, 64), (64, 256), (256, 1024), (1024, 40)]
    assert sum(isinstance(m, nn.LeakyReLU) for m in model.modules()) == 8
    batch = th.randn(3, 4, 40)
    assert model.encode(batch).shape == (3, 4, latent_dim)
    assert model(batch).shape == (3, 4, 40)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 40\)"):
        model.encode(th.randn(2, 39))


def test_normalisation_lives_in_the_encoder():
    shift, scale = np.full(3, 2.0), np.full(3, 4.0)
    model = ObservationAutoencoder(3, 2, hidden_dims=(8,), input_shift=shift, input_scale=scale)
    raw = th.tensor([[6.0, 2.0, -2.0]])
    plain = ObservationAutoencoder(3, 2, hidden_dims=(8,))
    plain.load_state_dict({k: v for k, v in model.state_dict().items() if "input_" not in k}, strict=False)
    th.testing.assert_close(model.encode(raw), plain.encode(th.tensor([[1.0, 0.0, -1.0]])))


# -- training ---------------------------------------------------------------------------------------
def test_training_reduces_the_loss_and_reports_both_losses():
    rows = collect_observations(small_rover_env(rover_spawn="uniform"), n_episodes=20, seed=0)
    # A larger step than the rover paper's 1e-4 so that a few epochs get past the initial plateau.
    result = train_autoencoder(rows, latent_dim=10, epochs=8, learning_rate=1e-3, seed=0)
    assert len(result.train_loss) == len(result.test_loss) == 8
    assert result.train_loss[-1] < 0.85 * result.train_loss[0]
    assert result.test_loss[-1] < 0.85 * result.test_loss[0]
    assert result.n_train + result.n_test == len(deduplicate(rows))
    assert result.n_test == round(0.2 * (result.n_train + result.n_test))
    assert not result.autoencoder.training
    # The reported test loss is the mean absolute error per value.
    _, test = split_observations(deduplicate(rows), 0.2, seed=0)
    with th.no_grad():
        direct = th.mean(th.abs(result.autoencoder(th.as_tensor(test)) - th.as_tensor(test))).item()
    assert result.test_loss[-1] == pytest.approx(direct, rel=1e-5)
    assert evaluate_autoencoder(result.autoencoder, test) == pytest.approx(direct, rel=1e-5)


def test_training_defaults_are_the_rover_papers():
    rows = np.random.default_rng(0).random((100, 40)).astype(np.float32)
    result = train_autoencoder(rows, epochs=1, device="auto")
    config = result.config
    assert (config["learning_rate"], config["weight_decay"], config["batch_size"]) == (1e-4, 1e-5, 64)
    assert (config["latent_dim"], config["test_fraction"], config["remove_duplicates"]) == (10, 0.2, True)
    assert config["adam_betas"] == (0.5, 0.999) and not config["normalize"]
    assert inspect.signature(train_autoencoder).parameters["epochs"].default == 200


def test_training_is_seeded():
    rows = np.random.default_rng(0).random((200, 6)).astype(np.float32)
    first = train_autoencoder(rows, latent_dim=2, epochs=2, hidden_dims=(16,), seed=3)
    second = train_autoencoder(rows, latent_dim=2, epochs=2, hidden_dims=(16,), seed=3)
    assert first.train_loss == second.train_loss and first.test_loss == second.test_loss


# -- save / load ------------------------------------------------------------------------------------
def test_save_load_round_trip(tmp_path):
    rows = np.random.default_rng(0).random((100, 40)).astype(np.float32)
    result = train_autoencoder(rows, latent_dim=5, epochs=2, normalize=True, seed=0)
    path = tmp_path / "models" / "ae5.pt"
    result.save(path)
    assert [p.name for p in path.parent.iterdir()] == ["ae5.pt"]  # the temp file was renamed away
    loaded = ObservationAutoencoder.load(path)
    assert loaded.config() == result.autoencoder.config()
    assert loaded.history == {"train_loss": result.train_loss, "test_loss": result.test_loss}
    batch = th.as_tensor(rows[:7])
    th.testing.assert_close(loaded(batch), result.autoencoder(batch))
    (tmp_path / "other.pt").write_bytes(b"")
    th.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="is not an observation autoencoder"):
        ObservationAutoencoder.load(tmp_path / "other.pt")


# -- the policy-side encoder ------------------------------------------------------------------------
def test_latent_encoder_frozen_or_fine_tuned(tmp_path):
    model = ObservationAutoencoder(40, 10)
    path = tmp_path / "ae.pt"
    model.save(path)
    frozen = LatentEncoder.from_file(path)
    assert (frozen.in_dim, frozen.latent_dim, frozen.features_dim, frozen.frozen) == (40, 10, 10, True)
    observations = th.randn(2, 3, 40)
    th.testing.assert_close(frozen(observations), model.encode(observations))
    assert not any(p.requires_grad for p in frozen.parameters())
    assert not frozen(observations).requires_grad

    tuned = LatentEncoder.from_file(path, frozen=False)
    tuned(observations).sum().backward()
    assert all(p.grad is not None for p in tuned.parameters())
    tuned.set_frozen(True)
    assert not any(p.requires_grad for p in tuned.parameters())


def test_latent_encoder_rebuilds_from_plain_kwargs_and_pickles(tmp_path):
    model = ObservationAutoencoder(40, 5)
    path = tmp_path / "ae.pt"
    model.save(path)
    kwargs = LatentEncoder.kwargs_from_file(path, frozen=True)
    assert {k: v for k, v in kwargs.items() if k != "weights"} == {
        "in_dim": 40,
        "latent_dim": 5,
        "hidden_dims": [1024, 256, 64, 32],
        "negative_slope": 0.01,
        "frozen": True,
    }
    observations = th.randn(4, 40)
    encoder = LatentEncoder(**kwargs)
    th.testing.assert_close(encoder(observations), model.encode(observations))
    # What model.save / load does: rebuild from the kwargs (here without weights), then load the state dict.
    rebuilt = LatentEncoder(**{**kwargs, "weights": None})
    rebuilt.load_state_dict(encoder.state_dict())
    th.testing.assert_close(rebuilt(observations), encoder(observations))
    unpickled = pickle.loads(pickle.dumps(encoder))
    th.testing.assert_close(unpickled(observations), encoder(observations))
    assert not any(p.requires_grad for p in unpickled.parameters())
    copied = LatentEncoder.from_autoencoder(model, frozen=False)
    th.testing.assert_close(copied(observations), encoder(observations))
    with pytest.raises(ValueError, match="holds a 40 -> 5 encoder"):
        LatentEncoder(40, 10, weights=path)
