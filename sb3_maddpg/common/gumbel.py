"""Gradient estimators for discrete actions.

MADDPG needs a differentiable action from a categorical policy. The paper uses the soft
Gumbel-softmax sample at temperature 1. Tilbury et al. (2023, "Revisiting the Gumbel-Softmax
in MADDPG") compared alternatives and found the straight-through variants better; the ones
they study are all here:

================================  =====================================================
``estimator``                     what the critic sees (forward) / what the actor gets (backward)
================================  =====================================================
``"soft"``                        the relaxed sample ``softmax((l + g) / tau)`` / its gradient
``"straight_through"`` (STGS)     the one-hot ``argmax(l + g)`` / the relaxed sample's gradient
``"gumbel_rao"`` (GRMC-K)         a one-hot sample / the relaxed gradient averaged over
                                  ``n_samples`` Gumbel draws conditioned on that sample
                                  (Paulus et al., 2021: lower variance than STGS)
``"gapped_straight_through"``     a one-hot sample / the gradient of a deterministic
(GST)                             perturbation keeping the sample ahead by ``gap``
                                  (Fan et al., 2022)
================================  =====================================================

The temperature ``tau`` is a float that the algorithm updates every env step from a schedule
(:mod:`~sb3_maddpg.common.schedules`), which gives the temperature-annealed variant (TAGS).
"""

from __future__ import annotations

from typing import Any

import torch as th
import torch.nn.functional as F

ESTIMATORS = ("soft", "straight_through", "gumbel_rao", "gapped_straight_through")

#: The extra options each estimator accepts (``gumbel_estimator_kwargs`` of the algorithms).
ESTIMATOR_OPTIONS: dict[str, tuple[str, ...]] = {
    "soft": (),
    "straight_through": (),
    "gumbel_rao": ("n_samples",),
    "gapped_straight_through": ("gap",),
}

#: What masked (padded) logits are set to: large enough to get zero probability, finite so no NaN.
MASKED_LOGIT = -1e9


def check_estimator(estimator: str, options: dict[str, Any] | None = None) -> None:
    """Raise a clear error for an unknown estimator or an option it does not take."""
    if estimator not in ESTIMATORS:
        raise ValueError(f"Unknown Gumbel-softmax estimator {estimator!r}: choose one of {ESTIMATORS}.")
    unknown = set(options or {}) - set(ESTIMATOR_OPTIONS[estimator])
    if unknown:
        accepted = ESTIMATOR_OPTIONS[estimator] or "none"
        raise ValueError(f"The estimator {estimator!r} takes no option {sorted(unknown)} (it accepts: {accepted}).")
    if options and int(options.get("n_samples", 1)) < 1:
        raise ValueError(f"n_samples must be at least 1, got {options['n_samples']}.")
    if options and float(options.get("gap", 1.0)) < 0:
        raise ValueError(f"gap must be non-negative, got {options['gap']}.")


def sample_gumbel_softmax(
    logits: th.Tensor,
    temperature: float,
    estimator: str = "soft",
    n_samples: int = 10,
    gap: float = 1.0,
) -> th.Tensor:
    """Differentiable sample from ``softmax(logits)``.

    :param logits: unnormalised log-probabilities, the last axis the actions
    :param temperature: the Gumbel-softmax temperature (> 0); lower is closer to one-hot
    :param estimator: one of :data:`ESTIMATORS` (see the module docstring)
    :param n_samples: ``"gumbel_rao"`` only: the conditional Gumbel draws averaged (K)
    :param gap: ``"gapped_straight_through"`` only: the logit margin of the sampled action
    :return: a tensor shaped like ``logits`` whose last axis sums to one
    """
    if estimator not in ESTIMATORS:
        raise ValueError(f"Unknown Gumbel-softmax estimator {estimator!r}: choose one of {ESTIMATORS}.")
    if temperature <= 0:
        raise ValueError(f"The Gumbel-softmax temperature must be positive, got {temperature}.")
    if estimator in ("soft", "straight_through"):
        return F.gumbel_softmax(logits, tau=temperature, hard=estimator == "straight_through", dim=-1)
    hard = F.one_hot(sample_categorical(logits), logits.shape[-1]).to(logits.dtype)
    if not (th.is_grad_enabled() and logits.requires_grad):
        return hard  # a target action: the surrogate would only be thrown away
    if estimator == "gumbel_rao":
        surrogate = _gumbel_rao_surrogate(logits, hard, temperature, n_samples)
    else:
        surrogate = _gapped_surrogate(logits, hard, temperature, gap)
    return hard - surrogate.detach() + surrogate  # torch's straight-through order: exact 0/1 forward values


def _gumbel_rao_surrogate(logits: th.Tensor, hard: th.Tensor, temperature: float, n_samples: int) -> th.Tensor:
    """The relaxed sample averaged over Gumbel noise conditioned on ``argmax(logits + G) = hard``.

    Drawn through exponentials (Paulus et al., 2021, appendix): with ``Z = sum exp(l)`` and
    ``E ~ Exp(1)``, the chosen action's perturbed logit is ``log Z - log E_c`` and every other
    one ``-log(E_j exp(-l_j) + E_c / Z)``, computed in log space so large logits do not overflow.
    """
    with th.no_grad():
        log_z = logits.logsumexp(dim=-1, keepdim=True)
        log_e = th.empty((n_samples, *logits.shape), dtype=logits.dtype, device=logits.device).exponential_().log()
        log_e_chosen = (log_e * hard).sum(dim=-1, keepdim=True)
        chosen = log_z - log_e_chosen
        others = -th.logaddexp(log_e - logits, log_e_chosen - log_z)
        noise = th.where(hard.bool(), chosen, others) - logits
    return F.softmax((logits + noise) / temperature, dim=-1).mean(dim=0)


def _gapped_surrogate(logits: th.Tensor, hard: th.Tensor, temperature: float, gap: float) -> th.Tensor:
    """Fan et al.'s deterministic perturbation: lift the sampled logit to the maximum and push
    every other logit at least ``gap`` below it."""
    with th.no_grad():
        max_logit = logits.max(dim=-1, keepdim=True).values
        chosen_logit = (logits * hard).sum(dim=-1, keepdim=True)
        lift = (max_logit - chosen_logit) * hard
        push = (logits + gap - max_logit).clamp(min=0.0) * (1.0 - hard)
    return F.softmax((logits + lift - push) / temperature, dim=-1)


def sample_categorical(logits: th.Tensor) -> th.Tensor:
    """Exact categorical samples (the argmax of Gumbel-perturbed logits), as integer indices."""
    gumbels = -th.empty_like(logits).exponential_().log()
    return (logits + gumbels).argmax(dim=-1)
