"""Exploration noise for ``n_envs`` envs drawn in one call, bit for bit SB3's ``VectorizedActionNoise``.

SB3 wraps an action noise in ``VectorizedActionNoise`` when it trains on several envs: a deep
copy per env, and one numpy call per env and step. For Gaussian noise one call does: numpy's
``normal(loc, scale)`` with ``(n_envs, *shape)`` arrays draws element by element in C order,
that is env 0's values, then env 1's, ..., exactly the draws of the per-env calls.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise, VectorizedActionNoise


class BatchedNormalActionNoise(VectorizedActionNoise):
    """SB3's ``VectorizedActionNoise`` of ``NormalActionNoise`` copies, drawn in one call.

    :param base_noise: the noise of one env
    :param n_envs: number of envs
    """

    def __init__(self, base_noise: NormalActionNoise, n_envs: int) -> None:
        super().__init__(base_noise, n_envs)
        self._mu = np.array(np.broadcast_to(base_noise._mu, (n_envs, *np.shape(base_noise._mu))))
        self._sigma = np.array(np.broadcast_to(base_noise._sigma, (n_envs, *np.shape(base_noise._sigma))))
        self._dtype = base_noise._dtype

    def __call__(self) -> np.ndarray:
        # SB3's NormalActionNoise draws from numpy's global generator: so must we, to draw the same values.
        return np.random.normal(self._mu, self._sigma).astype(self._dtype)  # noqa: NPY002


def vectorized_action_noise(noise: ActionNoise, n_envs: int) -> ActionNoise:
    """The noise SB3 would train ``n_envs`` envs with (``VectorizedActionNoise``), Gaussian noise in one call."""
    if n_envs <= 1 or isinstance(noise, VectorizedActionNoise):
        return noise
    if type(noise) is NormalActionNoise:
        return BatchedNormalActionNoise(noise, n_envs)
    return VectorizedActionNoise(noise, n_envs)
