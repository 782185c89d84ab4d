"""Gumbel-softmax estimators for discrete actions.

MADDPG needs a differentiable action from a categorical policy. The paper uses the soft
Gumbel-softmax sample at temperature 1; Tilbury et al. (2023) found straight-through
variants at temperatures around 0.5-0.7 better. Both are here, with the temperature a
float that the algorithm updates each step from a schedule.
"""

from __future__ import annotations

import torch as th
import torch.nn.functional as F

ESTIMATORS = ("soft", "straight_through")

#: What masked (padded) logits are set to: large enough to get zero probability, finite so no NaN.
MASKED_LOGIT = -1e9


def sample_gumbel_softmax(logits: th.Tensor, temperature: float, estimator: str = "soft") -> th.Tensor:
    """Differentiable sample from ``softmax(logits)``.

    :param logits: unnormalised log-probabilities, the last axis the actions
    :param temperature: the Gumbel-softmax temperature (> 0); lower is closer to one-hot
    :param estimator: ``"soft"`` (the relaxed sample, the paper's choice) or
        ``"straight_through"`` (one-hot forward, the relaxed sample's gradient backward)
    :return: a tensor shaped like ``logits`` whose last axis sums to one
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"Unknown Gumbel-softmax estimator {estimator!r}: choose one of {ESTIMATORS}.")
    if temperature <= 0:
        raise ValueError(f"The Gumbel-softmax temperature must be positive, got {temperature}.")
    return F.gumbel_softmax(logits, tau=temperature, hard=estimator == "straight_through", dim=-1)


def sample_categorical(logits: th.Tensor) -> th.Tensor:
    """Exact categorical samples (the argmax of Gumbel-perturbed logits), as integer indices."""
    gumbels = -th.empty_like(logits).exponential_().log()
    return (logits + gumbels).argmax(dim=-1)
