"""Optuna samplers and converters of MADDPG, IDDPG and MATD3 hyperparameters for rl-zoo3.

rl-zoo3 calls a sampler as ``sampler(trial, n_actions, n_envs, additional_args)`` inside
``--optimize`` and merges what it returns into the YAML hyperparameters; ``--trial-id`` reloads
a stored trial by passing its raw ``trial.params`` through the converter, before the YAML
strings are evaluated. Both go through :func:`convert_maddpg_params`, so a reloaded trial
builds exactly the model that was tuned.

``n_actions`` is ``action_space.shape[0]`` for a ``Box`` action space (the number of agents of a
joint env) and 0 otherwise: a sampler tunes the exploration noise for continuous actions and
the Gumbel-softmax estimator and temperature for discrete actions, never both.
"""

from __future__ import annotations

from typing import Any

import optuna
from torch import nn

from sb3_maddpg.common.gumbel import ESTIMATORS

#: The hidden sizes of actors and critics a trial picks from.
NET_ARCHS: dict[str, list[int]] = {"small": [64, 64], "medium": [128, 128], "big": [256, 256]}
TRAIN_FREQS = (1, 4, 16, 64, 100)


def sample_maddpg_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """Sample learning rate, gamma, tau, batch size, network size, train frequency and exploration.

    Continuous actions (``n_actions > 0``): the std of the Gaussian exploration noise.
    Discrete actions: the Gumbel-softmax estimator (any of
    :data:`~sb3_maddpg.common.gumbel.ESTIMATORS`, with its default options) and temperature.

    :param trial: the Optuna trial
    :param n_actions: first axis of a ``Box`` action space (0 for ``MultiDiscrete``)
    :param n_envs: number of parallel envs (unused: the settings do not depend on it)
    :param additional_args: rl-zoo3's extra arguments (HER settings; unused)
    :return: keyword arguments of the algorithm
    """
    params: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-2, log=True),
        "one_minus_gamma": trial.suggest_float("one_minus_gamma", 1e-3, 0.1, log=True),
        "tau": trial.suggest_float("tau", 1e-3, 0.05, log=True),
        "batch_size_pow": trial.suggest_int("batch_size_pow", 6, 10),  # 64 to 1024
        "net_arch": trial.suggest_categorical("net_arch", list(NET_ARCHS)),
        "train_freq": trial.suggest_categorical("train_freq", list(TRAIN_FREQS)),
    }
    if n_actions > 0:
        params["exploration_noise"] = trial.suggest_float("exploration_noise", 0.05, 0.5)
    else:
        params["gumbel_estimator"] = trial.suggest_categorical("gumbel_estimator", list(ESTIMATORS))
        params["gumbel_temperature"] = trial.suggest_float("gumbel_temperature", 0.3, 1.5)
    hyperparams = convert_maddpg_params(params, evaluate=True)
    # Shown in the study's report next to the raw parameters, as rl-zoo3 does.
    trial.set_user_attr("gamma", hyperparams["gamma"])
    trial.set_user_attr("batch_size", hyperparams["batch_size"])
    return hyperparams


def convert_maddpg_params(sampled_params: dict[str, Any], evaluate: bool = False) -> dict[str, Any]:
    """Turn a trial's raw parameters into algorithm keyword arguments.

    :param sampled_params: ``trial.params`` (or the dict the sampler built)
    :param evaluate: return ``policy_kwargs`` as a dict (inside ``--optimize``, where rl-zoo3
        has already evaluated the YAML strings); ``False`` returns rl-zoo3's string form, which
        ``--trial-id`` evaluates with the YAML values and which the run's ``config.yml`` keeps
        readable
    :return: keyword arguments of the algorithm
    """
    hyperparams = dict(sampled_params)
    if "one_minus_gamma" in hyperparams:
        hyperparams["gamma"] = 1.0 - hyperparams.pop("one_minus_gamma")
    if "batch_size_pow" in hyperparams:
        hyperparams["batch_size"] = 2 ** hyperparams.pop("batch_size_pow")
    if "net_arch" in hyperparams:
        net_arch = NET_ARCHS[hyperparams.pop("net_arch")]
        # The sampled policy_kwargs replace the YAML's: keep the paper's activation.
        hyperparams["policy_kwargs"] = (
            {"net_arch": net_arch, "activation_fn": nn.ReLU}
            if evaluate
            else f"dict(net_arch={net_arch}, activation_fn=nn.ReLU)"
        )
    return hyperparams


def sample_matd3_params(
    trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict[str, Any]
) -> dict[str, Any]:
    """MADDPG's search space (:func:`sample_maddpg_params`) and MATD3's own: the actor and target
    update delay and, for continuous actions, the std of the target policy smoothing noise.

    :param trial: the Optuna trial
    :param n_actions: first axis of a ``Box`` action space (0 for ``MultiDiscrete``)
    :param n_envs: number of parallel envs (unused)
    :param additional_args: rl-zoo3's extra arguments (unused)
    :return: keyword arguments of the algorithm
    """
    hyperparams = sample_maddpg_params(trial, n_actions, n_envs, additional_args)
    hyperparams["policy_delay"] = trial.suggest_int("policy_delay", 1, 3)
    if n_actions > 0:
        hyperparams["target_policy_noise"] = trial.suggest_float("target_policy_noise", 0.05, 0.5)
    return hyperparams


# IDDPG has MADDPG's hyperparameters: the same search space serves both (MATD3's raw parameters
# convert as MADDPG's: its own two need no conversion).
sample_iddpg_params = sample_maddpg_params
convert_iddpg_params = convert_maddpg_params
