"""Observation autoencoders: compress each agent's observation to a small latent (the rover paper's method).

The rover paper pretrains an autoencoder on observations from random play, then feeds the encoder's
latent to each agent's actor and critic instead of the raw observation. The pieces:

- :func:`collect_observations`: random play on any PettingZoo ``ParallelEnv``, every agent's
  observation stacked into one array;
- :func:`deduplicate` and :func:`split_observations`: unique rows, then an 80/20 split;
- :class:`ObservationAutoencoder`: encoder ``obs_dim -> 1024 -> 256 -> 64 -> 32 -> latent`` and
  the mirrored decoder, LeakyReLU between layers; :meth:`~ObservationAutoencoder.save` and
  :meth:`~ObservationAutoencoder.load`;
- :func:`train_autoencoder`: L1 loss, Adam (lr 1e-4, weight decay 1e-5), batch 64, 200 epochs,
  reshuffled every epoch; returns the train and test loss per epoch;
- :class:`LatentEncoder`: the trained encoder as a self-contained module for a policy's
  observation path, frozen or fine-tuned, built from plain keyword arguments (so it can sit in
  ``policy_kwargs`` and survive ``model.save`` / ``load``).

Example::

    from sb3_maddpg.common.autoencoder import LatentEncoder, collect_observations, train_autoencoder
    from sb3_maddpg.envs.rover.rover_domain_v0 import parallel_env

    observations = collect_observations(parallel_env(rover_spawn="uniform"), n_episodes=500, seed=0)
    result = train_autoencoder(observations, latent_dim=10, epochs=200, seed=0)
    result.autoencoder.save("rover_ae10.pt")
    encoder = LatentEncoder.from_file("rover_ae10.pt", frozen=True)  # (..., 40) -> (..., 10)
"""

from __future__ import annotations

import itertools
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from torch import nn

#: The rover paper's encoder widths between the input and the latent; the decoder mirrors them.
DEFAULT_HIDDEN_DIMS: tuple[int, ...] = (1024, 256, 64, 32)
_FILE_FORMAT = "sb3_maddpg.observation_autoencoder"
_FILE_VERSION = 1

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


# -- networks ---------------------------------------------------------------------------------------
def _mlp(sizes: Sequence[int], negative_slope: float) -> nn.Sequential:
    """Linear layers with LeakyReLU between them (none after the last: latents and outputs are unbounded)."""
    layers: list[nn.Module] = []
    for index, (size_in, size_out) in enumerate(itertools.pairwise(sizes)):
        if index > 0:
            layers.append(nn.LeakyReLU(negative_slope))
        layers.append(nn.Linear(size_in, size_out))
    return nn.Sequential(*layers)


class ObservationEncoder(nn.Module):
    """Observations ``(..., in_dim)`` to latents ``(..., latent_dim)``.

    :param in_dim: observation size
    :param latent_dim: latent size (the rover paper tries 5, 10 and 20)
    :param hidden_dims: widths between input and latent
    :param negative_slope: LeakyReLU slope
    :param input_shift: subtracted from the input before the network (default 0); a buffer
    :param input_scale: the shifted input is divided by it (default 1); a buffer
    """

    def __init__(
        self,
        in_dim: int,
        latent_dim: int = 10,
        hidden_dims: Sequence[int] = DEFAULT_HIDDEN_DIMS,
        negative_slope: float = 0.01,
        input_shift: np.ndarray | th.Tensor | None = None,
        input_scale: np.ndarray | th.Tensor | None = None,
    ) -> None:
        super().__init__()
        if in_dim < 1 or latent_dim < 1:
            raise ValueError(f"in_dim and latent_dim must be >= 1, got {in_dim} and {latent_dim}.")
        self.in_dim, self.latent_dim = int(in_dim), int(latent_dim)
        self.hidden_dims, self.negative_slope = tuple(int(h) for h in hidden_dims), float(negative_slope)
        self.register_buffer("input_shift", _vector(input_shift, self.in_dim, 0.0))
        self.register_buffer("input_scale", _vector(input_scale, self.in_dim, 1.0))
        self.net = _mlp([self.in_dim, *self.hidden_dims, self.latent_dim], self.negative_slope)

    def forward(self, observations: th.Tensor) -> th.Tensor:
        if observations.shape[-1] != self.in_dim:
            raise ValueError(
                f"The encoder expects observations of shape (..., {self.in_dim}), got {tuple(observations.shape)}."
            )
        return self.net((observations - self.input_shift) / self.input_scale)

    def config(self) -> dict[str, Any]:
        """The constructor arguments (without the buffers, which are in the state dict)."""
        return {
            "in_dim": self.in_dim,
            "latent_dim": self.latent_dim,
            "hidden_dims": list(self.hidden_dims),
            "negative_slope": self.negative_slope,
        }


def _vector(value: np.ndarray | th.Tensor | None, size: int, default: float) -> th.Tensor:
    if value is None:
        return th.full((size,), default, dtype=th.float32)
    tensor = th.as_tensor(np.asarray(value, dtype=np.float32)).reshape(-1)
    if tensor.shape != (size,):
        raise ValueError(f"Expected {size} values for the input normalisation, got {tuple(tensor.shape)}.")
    return tensor


class ObservationAutoencoder(nn.Module):
    """Encoder and mirrored decoder; ``forward`` returns the reconstruction in the input's units.

    :param obs_dim: observation size
    :param latent_dim: latent size
    :param hidden_dims: the encoder's widths between input and latent (the decoder reverses them)
    :param negative_slope: LeakyReLU slope
    :param input_shift: per-value shift of the input normalisation (default none)
    :param input_scale: per-value scale of the input normalisation (default none)
    """

    def __init__(
        self,
        obs_dim: int,
        latent_dim: int = 10,
        hidden_dims: Sequence[int] = DEFAULT_HIDDEN_DIMS,
        negative_slope: float = 0.01,
        input_shift: np.ndarray | th.Tensor | None = None,
        input_scale: np.ndarray | th.Tensor | None = None,
    ) -> None:
        super().__init__()
        self.encoder = ObservationEncoder(obs_dim, latent_dim, hidden_dims, negative_slope, input_shift, input_scale)
        hidden = self.encoder.hidden_dims
        self.decoder = _mlp([self.encoder.latent_dim, *reversed(hidden), self.encoder.in_dim], negative_slope)
        #: per-epoch losses of the last training ({"train_loss": [...], "test_loss": [...]}), saved with the model
        self.history: dict[str, list[float]] = {}

    @property
    def obs_dim(self) -> int:
        return self.encoder.in_dim

    @property
    def latent_dim(self) -> int:
        return self.encoder.latent_dim

    def encode(self, observations: th.Tensor) -> th.Tensor:
        return self.encoder(observations)

    def decode(self, latents: th.Tensor) -> th.Tensor:
        # The decoder works in normalised units; undo the encoder's normalisation.
        return self.decoder(latents) * self.encoder.input_scale + self.encoder.input_shift

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.decode(self.encode(observations))

    def config(self) -> dict[str, Any]:
        config = self.encoder.config()
        config["obs_dim"] = config.pop("in_dim")
        return config

    def save(self, path: str | os.PathLike, history: dict[str, list[float]] | None = None) -> None:
        """Write config, weights and (optionally) the loss history; atomic (temp file + ``os.replace``).

        :param path: destination file
        :param history: e.g. ``{"train_loss": [...], "test_loss": [...]}``; default: ``self.history``
        """
        history = self.history if history is None else history
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        payload = {
            "format": _FILE_FORMAT,
            "version": _FILE_VERSION,
            "config": self.config(),
            "state_dict": {key: value.detach().cpu() for key, value in self.state_dict().items()},
            "history": {key: [float(v) for v in values] for key, values in history.items()},
        }
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(handle, "wb") as file:
                th.save(payload, file)
            os.replace(temporary, path)
        except BaseException:
            if os.path.exists(temporary):
                os.remove(temporary)
            raise

    @classmethod
    def load(cls, path: str | os.PathLike, device: str | th.device = "cpu") -> ObservationAutoencoder:
        """Rebuild an autoencoder written by :meth:`save` (its loss history is in ``.history``)."""
        payload = _read(path)
        model = cls(**payload["config"])
        model.load_state_dict(payload["state_dict"])
        model.history = payload.get("history", {})
        return model.to(device)


def _read(path: str | os.PathLike) -> dict[str, Any]:
    payload = th.load(Path(path), map_location="cpu", weights_only=True)
    if not isinstance(payload, dict) or payload.get("format") != _FILE_FORMAT:
        raise ValueError(f"{path} is not an observation autoencoder written by ObservationAutoencoder.save().")
    if payload.get("version", 0) > _FILE_VERSION:
        raise ValueError(f"{path} was written by a newer sb3-maddpg (format {payload['version']}): upgrade to load it.")
    return payload


# -- the policy-side module -----------------------------------------------------------------------------
class LatentEncoder(nn.Module):
    """A trained encoder for a policy's observation path: ``(..., in_dim) -> (..., latent_dim)``.

    Built from plain keyword arguments, so that it can be created from ``policy_kwargs`` (and
    re-created by ``model.load``, whose saved state dict then restores the weights). Frozen, its
    parameters do not require gradients (an optimiser over the policy leaves them alone); not
    frozen, it is fine-tuned with the policy.

    :param in_dim: observation size
    :param latent_dim: latent size
    :param hidden_dims: widths between input and latent
    :param negative_slope: LeakyReLU slope
    :param frozen: keep the weights fixed
    :param weights: initial weights: an encoder ``state_dict``, or the path of a file written by
        :meth:`ObservationAutoencoder.save` (the file is read once, here)
    """

    def __init__(
        self,
        in_dim: int,
        latent_dim: int,
        hidden_dims: Sequence[int] = DEFAULT_HIDDEN_DIMS,
        negative_slope: float = 0.01,
        frozen: bool = True,
        weights: dict[str, th.Tensor] | str | os.PathLike | None = None,
    ) -> None:
        super().__init__()
        self.encoder = ObservationEncoder(in_dim, latent_dim, hidden_dims, negative_slope)
        if isinstance(weights, (str, os.PathLike)):
            weights = LatentEncoder._weights_from_file(weights, in_dim, latent_dim)
        if weights is not None:
            self.encoder.load_state_dict(weights)
        self.set_frozen(frozen)

    @property
    def in_dim(self) -> int:
        return self.encoder.in_dim

    @property
    def latent_dim(self) -> int:
        return self.encoder.latent_dim

    @property
    def features_dim(self) -> int:
        """The output size, under SB3's features-extractor name."""
        return self.encoder.latent_dim

    def set_frozen(self, frozen: bool = True) -> LatentEncoder:
        """Freeze (no gradients) or unfreeze (fine-tune) the encoder's weights."""
        self.frozen = bool(frozen)
        for parameter in self.encoder.parameters():
            parameter.requires_grad_(not self.frozen)
        return self

    def forward(self, observations: th.Tensor) -> th.Tensor:
        return self.encoder(observations)

    @staticmethod
    def _weights_from_file(path: str | os.PathLike, in_dim: int, latent_dim: int) -> dict[str, th.Tensor]:
        payload = _read(path)
        config = payload["config"]
        if (config["obs_dim"], config["latent_dim"]) != (in_dim, latent_dim):
            raise ValueError(
                f"{path} holds a {config['obs_dim']} -> {config['latent_dim']} encoder, but in_dim={in_dim} and "
                f"latent_dim={latent_dim} were asked for: LatentEncoder.kwargs_from_file reads them from the file."
            )
        prefix = "encoder."
        return {key[len(prefix) :]: value for key, value in payload["state_dict"].items() if key.startswith(prefix)}

    @staticmethod
    def kwargs_from_file(path: str | os.PathLike, frozen: bool = True) -> dict[str, Any]:
        """Keyword arguments that rebuild the file's encoder, weights included (no file needed later).

        Put them where the policy builds its encoder, e.g. ``policy_kwargs={..., "encoder_kwargs": kwargs}``.
        """
        payload = _read(path)
        config = payload["config"]
        return {
            "in_dim": config["obs_dim"],
            "latent_dim": config["latent_dim"],
            "hidden_dims": list(config["hidden_dims"]),
            "negative_slope": config["negative_slope"],
            "frozen": frozen,
            "weights": LatentEncoder._weights_from_file(path, config["obs_dim"], config["latent_dim"]),
        }

    @classmethod
    def from_file(cls, path: str | os.PathLike, frozen: bool = True) -> LatentEncoder:
        """The encoder of a file written by :meth:`ObservationAutoencoder.save`."""
        return cls(**cls.kwargs_from_file(path, frozen))

    @classmethod
    def from_autoencoder(cls, autoencoder: ObservationAutoencoder, frozen: bool = True) -> LatentEncoder:
        """A copy of a trained autoencoder's encoder (later training of either leaves the other alone)."""
        config = autoencoder.encoder.config()
        weights = {key: value.detach().clone().cpu() for key, value in autoencoder.encoder.state_dict().items()}
        return cls(**config, frozen=frozen, weights=weights)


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
    obs_dim = train_rows.shape[1]
    generator = th.Generator().manual_seed(seed if seed is not None else int(np.random.SeedSequence().entropy % 2**63))
    if autoencoder is None:
        shift = scale = None
        if normalize:
            shift = train_rows.mean(axis=0)
            scale = np.where(train_rows.std(axis=0) > 1e-6, train_rows.std(axis=0), 1.0)
        with th.random.fork_rng(devices=[]):
            th.manual_seed(int(th.randint(2**62, (1,), generator=generator)))
            autoencoder = ObservationAutoencoder(obs_dim, latent_dim, hidden_dims, negative_slope, shift, scale)
    elif autoencoder.obs_dim != obs_dim:
        raise ValueError(f"The autoencoder takes {autoencoder.obs_dim} values, the observations have {obs_dim}.")
    if str(device) == "auto":
        device = "cuda" if th.cuda.is_available() else "cpu"
    autoencoder = autoencoder.to(device)
    optimizer = th.optim.Adam(
        autoencoder.parameters(), lr=learning_rate, weight_decay=weight_decay, betas=tuple(adam_betas)
    )
    loss_fn = nn.L1Loss()
    train_tensor = th.as_tensor(train_rows, device=device)
    test_tensor = th.as_tensor(test_rows, device=device)
    result = AutoencoderTrainingResult(
        autoencoder,
        n_train=len(train_rows),
        n_test=len(test_rows),
        config={
            "latent_dim": autoencoder.latent_dim,
            "epochs": epochs,
            "batch_size": batch_size,
            "learning_rate": learning_rate,
            "weight_decay": weight_decay,
            "adam_betas": tuple(adam_betas),
            "normalize": normalize,
            "remove_duplicates": remove_duplicates,
            "test_fraction": test_fraction,
            "seed": seed,
        },
    )
    start = time.perf_counter()
    for epoch in range(epochs):
        autoencoder.train()
        order = th.randperm(len(train_tensor), generator=generator).to(device)
        total = 0.0
        for begin in range(0, len(order), batch_size):
            batch = train_tensor[order[begin : begin + batch_size]]
            loss = loss_fn(autoencoder(batch), batch)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            total += loss.item() * len(batch)
        result.train_loss.append(total / len(order))
        result.test_loss.append(evaluate_autoencoder(autoencoder, test_tensor, batch_size=4096))
        if verbose and (epoch % 10 == 0 or epoch == epochs - 1):
            print(
                f"epoch {epoch + 1}/{epochs}: train L1 {result.train_loss[-1]:.5f}, test L1 {result.test_loss[-1]:.5f}"
            )
    result.seconds = time.perf_counter() - start
    autoencoder.eval()
    autoencoder.history = result.history
    return result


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
