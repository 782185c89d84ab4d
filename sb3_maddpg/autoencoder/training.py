"""Training observation autoencoders: the data from random play, and the rover paper's recipe.

The networks, their files and the policy's :class:`~sb3_maddpg.autoencoder.networks.LatentEncoder`
are in :mod:`sb3_maddpg.autoencoder.networks`; here:

- :func:`collect_observations`: random play on any PettingZoo ``ParallelEnv``, every agent's
  observation stacked into one array;
- :func:`deduplicate` and :func:`split_observations`: unique rows, then an 80/20 split;
- :func:`train_autoencoder`: L1 loss, Adam (lr 1e-4, weight decay 1e-5), batch 64, 200 epochs,
  reshuffled every epoch; returns the train and test loss per epoch;
- :func:`evaluate_autoencoder`: the mean L1 reconstruction error on held-out rows.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch as th
from torch import nn

from sb3_maddpg.autoencoder.networks import DEFAULT_HIDDEN_DIMS, ObservationAutoencoder

#: ``policy(agent, observation, rng) -> action``; ``None`` samples each agent's action space.
RandomPolicy = Callable[[str, np.ndarray, np.random.Generator], Any]


# -- data -------------------------------------------------------------------------------------------
def _as_parallel_env(env: Any) -> Any:
    """The PettingZoo parallel env behind ``env`` (itself, a JointEnv, or a gymnasium-made JointEnv)."""
    for candidate in (env, getattr(env, "unwrapped", None)):
        if candidate is None:
            continue
        inner = getattr(candidate, "par_env", None)
        if inner is not None:
            return inner
        if hasattr(candidate, "possible_agents") and hasattr(candidate, "observation_space"):
            return candidate
    raise TypeError(
        f"collect_observations needs a PettingZoo ParallelEnv (or a JointEnv around one), got {type(env).__name__}."
    )


def collect_observations(
    env: Any,
    n_episodes: int,
    seed: int | None = 0,
    agents: Sequence[str] | None = None,
    policy: RandomPolicy | None = None,
    max_steps: int | None = None,
) -> np.ndarray:
    """Play random episodes and stack every agent's observations (reset and every step).

    :param env: a PettingZoo ``ParallelEnv``, or a :class:`~sb3_maddpg.envs.joint_env.JointEnv`
        (also as made by ``gymnasium.make``), whose parallel env is then used
    :param n_episodes: number of episodes to play
    :param seed: seeds the episodes and the random actions; ``None`` for fresh entropy
    :param agents: whose observations to keep (default: all); they must share one observation size
    :param policy: ``policy(agent, observation, rng) -> action``; by default each agent's action
        space is sampled uniformly
    :param max_steps: stop an episode after this many steps (default: when the env ends it)
    :return: ``(n_observations, obs_dim)`` float32
    """
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}.")
    par_env = _as_parallel_env(env)
    chosen = list(agents) if agents is not None else list(par_env.possible_agents)
    unknown = sorted(set(chosen) - set(par_env.possible_agents))
    if unknown:
        raise ValueError(f"Unknown agents {unknown}; the env's agents are {list(par_env.possible_agents)}.")
    dims = {agent: int(np.prod(par_env.observation_space(agent).shape)) for agent in chosen}
    if len(set(dims.values())) > 1:
        raise ValueError(
            f"The agents' observation sizes differ ({dims}): one autoencoder needs one size. "
            "Pass agents=[...] with agents of one size, and train one autoencoder per size."
        )
    rng = np.random.default_rng(seed)
    # Every seed below is drawn from one generator, so two collections with different seeds share no episode.
    for agent in par_env.possible_agents:
        par_env.action_space(agent).seed(int(rng.integers(2**31)))
    episode_seeds = rng.integers(2**31, size=n_episodes)
    rows: list[np.ndarray] = []
    for episode in range(n_episodes):
        observations, _ = par_env.reset(seed=int(episode_seeds[episode]))
        rows.extend(np.asarray(observations[agent], dtype=np.float32).reshape(-1) for agent in chosen)
        steps = 0
        while par_env.agents and (max_steps is None or steps < max_steps):
            if policy is None:
                actions = {agent: par_env.action_space(agent).sample() for agent in par_env.agents}
            else:
                actions = {agent: policy(agent, observations[agent], rng) for agent in par_env.agents}
            observations, *_ = par_env.step(actions)
            rows.extend(
                np.asarray(observations[agent], dtype=np.float32).reshape(-1)
                for agent in chosen
                if agent in observations
            )
            steps += 1
    return np.stack(rows)


def deduplicate(observations: np.ndarray) -> np.ndarray:
    """The unique rows, in order of first appearance.

    :param observations: ``(n, obs_dim)``
    :return: ``(n_unique, obs_dim)``
    """
    observations = np.asarray(observations)
    if observations.ndim != 2:
        raise ValueError(f"observations must be 2-D (n, obs_dim), got shape {observations.shape}.")
    _, first = np.unique(observations, axis=0, return_index=True)
    return observations[np.sort(first)]


def split_observations(
    observations: np.ndarray, test_fraction: float = 0.2, seed: int | None = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Shuffle, then split into train and test rows (80/20 by default).

    :param observations: ``(n, obs_dim)``, at least 2 rows
    :param test_fraction: share of rows for the test set, in ``(0, 1)``
    :param seed: seed of the shuffle
    :return: ``(train, test)``, each keeping at least one row
    """
    if not 0.0 < test_fraction < 1.0:
        raise ValueError(f"test_fraction must be in (0, 1), got {test_fraction}.")
    n = len(observations)
    if n < 2:
        raise ValueError(f"Need at least 2 observations to split, got {n}: collect more episodes.")
    n_test = min(max(1, round(n * test_fraction)), n - 1)
    order = np.random.default_rng(seed).permutation(n)
    return observations[order[n_test:]], observations[order[:n_test]]


# -- training ---------------------------------------------------------------------------------------
@dataclass
class AutoencoderTrainingResult:
    """What :func:`train_autoencoder` returns.

    :param autoencoder: the trained model (in eval mode, on the training device)
    :param train_loss: mean L1 reconstruction error per value, per epoch, over the training batches
    :param test_loss: the same on the held-out rows after each epoch
    :param n_train: training rows (after de-duplication)
    :param n_test: test rows
    :param seconds: wall-clock training time
    :param config: the training settings
    """

    autoencoder: ObservationAutoencoder
    train_loss: list[float] = field(default_factory=list)
    test_loss: list[float] = field(default_factory=list)
    n_train: int = 0
    n_test: int = 0
    seconds: float = 0.0
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def history(self) -> dict[str, list[float]]:
        return {"train_loss": self.train_loss, "test_loss": self.test_loss}

    def save(self, path: str | os.PathLike) -> None:
        """Save the autoencoder with its loss history."""
        self.autoencoder.save(path, history=self.history)


def train_autoencoder(
    observations: np.ndarray | tuple[np.ndarray, np.ndarray],
    latent_dim: int = 10,
    epochs: int = 200,
    batch_size: int = 64,
    learning_rate: float = 1e-4,
    weight_decay: float = 1e-5,
    adam_betas: tuple[float, float] = (0.5, 0.999),
    hidden_dims: Sequence[int] = DEFAULT_HIDDEN_DIMS,
    negative_slope: float = 0.01,
    normalize: bool = False,
    remove_duplicates: bool = True,
    test_fraction: float = 0.2,
    seed: int | None = 0,
    device: str | th.device = "cpu",
    autoencoder: ObservationAutoencoder | None = None,
    verbose: int = 0,
) -> AutoencoderTrainingResult:
    """Train an observation autoencoder with the rover paper's recipe.

    :param observations: ``(n, obs_dim)`` rows (de-duplicated and split here), or a ready ``(train, test)`` pair
    :param latent_dim: latent size (5, 10 or 20 in the rover paper)
    :param epochs: passes over the training rows, reshuffled every epoch
    :param batch_size: rows per gradient step
    :param learning_rate: Adam's learning rate
    :param weight_decay: Adam's (L2) weight decay
    :param adam_betas: Adam's betas; the rover paper lists "momentum 0.5", read here as beta1
    :param hidden_dims: encoder widths between input and latent
    :param negative_slope: LeakyReLU slope
    :param normalize: standardise each input value with the training rows' mean and std (kept in the
        encoder, so it applies to the policy's observations too); the rover paper does not
    :param remove_duplicates: drop repeated rows before splitting (the rover paper does)
    :param test_fraction: share of rows held out
    :param seed: seeds the split, the initial weights and the shuffling
    :param device: torch device, or ``"auto"`` (CUDA when available)
    :param autoencoder: continue training this model instead of building a new one
    :param verbose: 1 prints the losses every 10 epochs
    :return: the model and the per-epoch train and test L1 losses
    """
    if epochs < 1 or batch_size < 1:
        raise ValueError(f"epochs and batch_size must be >= 1, got {epochs} and {batch_size}.")
    train_rows, test_rows = _train_and_test_rows(observations, remove_duplicates, test_fraction, seed)
    generator = th.Generator().manual_seed(seed if seed is not None else int(np.random.SeedSequence().entropy % 2**63))
    if autoencoder is None:
        autoencoder = _new_autoencoder(train_rows, latent_dim, hidden_dims, negative_slope, normalize, generator)
    if autoencoder.obs_dim != train_rows.shape[1]:
        raise ValueError(f"The autoencoder takes {autoencoder.obs_dim} values, the rows have {train_rows.shape[1]}.")
    if str(device) == "auto":
        device = "cuda" if th.cuda.is_available() else "cpu"
    autoencoder = autoencoder.to(device)
    optimizer = th.optim.Adam(
        autoencoder.parameters(), lr=learning_rate, weight_decay=weight_decay, betas=tuple(adam_betas)
    )
    config = dict(latent_dim=autoencoder.latent_dim, epochs=epochs, batch_size=batch_size, learning_rate=learning_rate)
    config |= dict(weight_decay=weight_decay, adam_betas=tuple(adam_betas), normalize=normalize)
    config |= dict(remove_duplicates=remove_duplicates, test_fraction=test_fraction, seed=seed)
    result = AutoencoderTrainingResult(autoencoder, n_train=len(train_rows), n_test=len(test_rows), config=config)
    train_tensor, test_tensor = th.as_tensor(train_rows, device=device), th.as_tensor(test_rows, device=device)
    _fit(result, optimizer, train_tensor, test_tensor, generator, verbose)
    return result


def _fit(
    result: AutoencoderTrainingResult,
    optimizer: th.optim.Optimizer,
    train_rows: th.Tensor,
    test_rows: th.Tensor,
    generator: th.Generator,
    verbose: int,
) -> None:
    """Train ``result.autoencoder`` for the configured epochs, recording the losses and the time in ``result``."""
    autoencoder, epochs, batch_size = result.autoencoder, result.config["epochs"], result.config["batch_size"]
    start = time.perf_counter()
    for epoch in range(epochs):
        result.train_loss.append(_train_epoch(autoencoder, optimizer, train_rows, batch_size, generator))
        result.test_loss.append(evaluate_autoencoder(autoencoder, test_rows, batch_size=4096))
        if verbose and (epoch % 10 == 0 or epoch == epochs - 1):
            print(
                f"epoch {epoch + 1}/{epochs}: train L1 {result.train_loss[-1]:.5f}, test L1 {result.test_loss[-1]:.5f}"
            )
    result.seconds = time.perf_counter() - start
    autoencoder.eval()
    autoencoder.history = result.history


def _train_and_test_rows(
    observations: np.ndarray | tuple[np.ndarray, np.ndarray],
    remove_duplicates: bool,
    test_fraction: float,
    seed: int | None,
) -> tuple[np.ndarray, np.ndarray]:
    """The ready ``(train, test)`` pair, or the rows de-duplicated and split."""
    if isinstance(observations, tuple):
        train_rows, test_rows = (np.asarray(rows, dtype=np.float32) for rows in observations)
    else:
        rows = np.asarray(observations, dtype=np.float32)
        if remove_duplicates:
            rows = deduplicate(rows)
        train_rows, test_rows = split_observations(rows, test_fraction, seed)
    if train_rows.ndim != 2 or test_rows.ndim != 2 or train_rows.shape[1] != test_rows.shape[1]:
        raise ValueError(
            f"Expected 2-D train and test rows of one width, got {train_rows.shape} and {test_rows.shape}."
        )
    return train_rows, test_rows


def _new_autoencoder(
    train_rows: np.ndarray,
    latent_dim: int,
    hidden_dims: Sequence[int],
    negative_slope: float,
    normalize: bool,
    generator: th.Generator,
) -> ObservationAutoencoder:
    """A fresh autoencoder, its initial weights drawn from ``generator`` (torch's global generator untouched)."""
    shift = scale = None
    if normalize:
        shift = train_rows.mean(axis=0)
        scale = np.where(train_rows.std(axis=0) > 1e-6, train_rows.std(axis=0), 1.0)
    with th.random.fork_rng(devices=[]):
        th.manual_seed(int(th.randint(2**62, (1,), generator=generator)))
        return ObservationAutoencoder(
            train_rows.shape[1],
            latent_dim,
            hidden_dims=hidden_dims,
            negative_slope=negative_slope,
            input_shift=shift,
            input_scale=scale,
        )


def _train_epoch(
    autoencoder: ObservationAutoencoder,
    optimizer: th.optim.Optimizer,
    rows: th.Tensor,
    batch_size: int,
    generator: th.Generator,
) -> float:
    """One pass over ``rows`` in a fresh order; the mean L1 loss per value over the pass."""
    autoencoder.train()
    order = th.randperm(len(rows), generator=generator).to(rows.device)
    total = 0.0
    for begin in range(0, len(order), batch_size):
        batch = rows[order[begin : begin + batch_size]]
        loss = nn.functional.l1_loss(autoencoder(batch), batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        total += loss.item() * len(batch)
    return total / len(order)


def evaluate_autoencoder(
    autoencoder: ObservationAutoencoder, observations: np.ndarray | th.Tensor, batch_size: int = 4096
) -> float:
    """Mean L1 reconstruction error per value over ``observations`` (no gradients)."""
    device = next(autoencoder.parameters()).device
    rows = th.as_tensor(
        np.asarray(observations, dtype=np.float32) if isinstance(observations, np.ndarray) else observations
    )
    rows = rows.to(device)
    was_training = autoencoder.training
    autoencoder.eval()
    total = 0.0
    with th.no_grad():
        for begin in range(0, len(rows), batch_size):
            batch = rows[begin : begin + batch_size]
            total += th.sum(th.abs(autoencoder(batch) - batch)).item()
    autoencoder.train(was_training)
    return total / max(1, rows.numel())
