"""Observation autoencoders: compress each agent's observation to a small latent (the rover paper's method).

The rover paper pretrains an autoencoder on observations from random play, then feeds the encoder's
latent to each agent's actor and critic instead of the raw observation. The pieces (the data and
the training are in :mod:`sb3_maddpg.autoencoder.training`):

- :func:`~sb3_maddpg.autoencoder.training.collect_observations`: random play on any
  PettingZoo ``ParallelEnv``, every agent's observation stacked into one array;
- :class:`ObservationAutoencoder`: encoder ``obs_dim -> 1024 -> 256 -> 64 -> 32 -> latent`` and
  the mirrored decoder, LeakyReLU between layers; :meth:`~ObservationAutoencoder.save` and
  :meth:`~ObservationAutoencoder.load`;
- :func:`~sb3_maddpg.autoencoder.training.train_autoencoder`: L1 loss, Adam (lr 1e-4,
  weight decay 1e-5), batch 64, 200 epochs, reshuffled every epoch; returns the train and test
  loss per epoch;
- :class:`LatentEncoder`: the trained encoder as a self-contained module for a policy's
  observation path, frozen or fine-tuned, built from plain keyword arguments (so it can sit in
  ``policy_kwargs`` and survive ``model.save`` / ``load``).

Example::

    from sb3_maddpg.autoencoder import LatentEncoder, collect_observations, train_autoencoder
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
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from torch import nn

#: The rover paper's encoder widths between the input and the latent; the decoder mirrors them.
DEFAULT_HIDDEN_DIMS: tuple[int, ...] = (1024, 256, 64, 32)
_FILE_FORMAT = "sb3_maddpg.observation_autoencoder"
_FILE_VERSION = 1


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
    :param encoder_options: :class:`ObservationEncoder`'s ``hidden_dims`` (the decoder reverses them),
        ``negative_slope`` (the decoder's too), ``input_shift`` and ``input_scale``
    """

    def __init__(self, obs_dim: int, latent_dim: int = 10, **encoder_options: Any) -> None:
        super().__init__()
        self.encoder = ObservationEncoder(obs_dim, latent_dim, **encoder_options)
        sizes = [self.encoder.latent_dim, *reversed(self.encoder.hidden_dims), self.encoder.in_dim]
        self.decoder = _mlp(sizes, self.encoder.negative_slope)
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
