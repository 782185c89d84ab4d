"""``VecNormalize``'s statistics as plain data, so that reading them runs no code from a file.

SB3 saves a ``VecNormalize`` by pickling it (``vecnormalize.pkl``, which rl-zoo3 writes beside a
run's model and reads back in ``enjoy``, ``record_video`` and ``train -i``). sb3-maddpg writes the
same settings and statistics as JSON (``vecnormalize.json``, beside the pickle) and reads that
instead; the pickle is unpickled only with the opt-in (see
:mod:`~sb3_maddpg.common.persistence.plain`). Resumable checkpoints hold the same statistics.
"""

from __future__ import annotations

import json
import math
import pathlib
from contextlib import AbstractContextManager
from typing import Any
from unittest import mock

import numpy as np
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_maddpg.common.persistence.files import parse_json, read_file_bytes, write_atomically
from sb3_maddpg.common.persistence.plain import (
    ALLOW_PICKLE_ENV_VAR,
    FORMAT_VERSION,
    PickleRequiredError,
    from_plain,
    pickle_allowed,
    to_plain,
)

#: The settings a ``VecNormalize`` is built with, as its file stores them.
SETTINGS = ("norm_obs", "norm_reward", "clip_obs", "clip_reward", "gamma", "epsilon", "norm_obs_keys")
#: The key of :func:`write_vec_normalize`'s JSON that names its format.
FORMAT_KEY = "sb3_maddpg_vec_normalize"


def _running_means(env: VecNormalize) -> dict[str, RunningMeanStd]:
    """The observation statistics by key (``""`` for a non-dict observation space)."""
    if not env.norm_obs:
        return {}
    return dict(env.obs_rms) if isinstance(env.obs_rms, dict) else {"": env.obs_rms}


def vec_normalize_statistics(env: VecNormalize, returns: bool = True) -> dict[str, Any]:
    """The running statistics (and, with ``returns``, each env's discounted return so far) as plain data."""
    state = {
        "ret_rms": to_plain(vars(env.ret_rms)),
        "obs_rms_by_key": {key: to_plain(vars(rms)) for key, rms in _running_means(env).items()},
    }
    if returns:
        state["returns"] = to_plain(env.returns)
    return state


def set_vec_normalize_statistics(env: VecNormalize, state: dict[str, Any], source: str = "the state") -> None:
    """Put :func:`vec_normalize_statistics`'s values into ``env`` (the returns only where the state has them).

    :raises ValueError: when the observation statistics do not fit ``env``'s observation space
    """
    current = _running_means(env)
    if not isinstance(state, dict) or "ret_rms" not in state:
        raise ValueError(f"{source} has no VecNormalize statistics (its key 'ret_rms' is missing).")
    saved = state.get("obs_rms_by_key", {"": state["obs_rms"]} if "obs_rms" in state else {})
    if not isinstance(saved, dict) or set(current) - set(saved):
        raise ValueError(
            f"{source} has no observation statistics for {sorted(set(current) - set(saved or {}))} (its key "
            "'obs_rms_by_key'), but the env normalises its observations: load the statistics saved with this env."
        )
    ret_rms = check_running_mean_std(from_plain(state["ret_rms"]), f"{source}, key 'ret_rms'")
    for key, rms in saved.items():
        values = check_running_mean_std(from_plain(rms), f"{source}, key 'obs_rms_by_key'[{key!r}]")
        if key not in current or values["mean"].shape != current[key].mean.shape:
            expected = {name: rms.mean.shape for name, rms in current.items()}
            found = {name: from_plain(item)["mean"].shape for name, item in saved.items()}
            raise ValueError(
                f"The observation statistics of {source} have shapes {found}, but this env's are {expected}: "
                "load the statistics saved with this env id and these env_kwargs."
            )
        vars(current[key]).update(values)
    vars(env.ret_rms).update(ret_rms)
    if "returns" in state:
        returns = from_plain(state["returns"])
        if not (isinstance(returns, np.ndarray) and returns.shape == env.returns.shape and np.isfinite(returns).all()):
            raise ValueError(f"{source}, key 'returns': not {env.returns.shape[0]} finite discounted returns.")
        env.returns = returns


def check_running_mean_std(values: Any, source: str) -> dict[str, Any]:
    """A ``RunningMeanStd``'s attributes: ``mean`` and ``var`` finite arrays of one shape, ``var >= 0``, ``count``
    finite and > 0 (a NaN or negative variance would give NaN or constant observations).

    :raises ValueError: naming ``source`` and the attribute
    """
    if not isinstance(values, dict) or set(values) != {"mean", "var", "count"}:
        found = sorted(values) if isinstance(values, dict) else type(values).__name__
        raise ValueError(f"{source}: a running mean and variance holds 'mean', 'var' and 'count', not {found}.")
    mean, var, count = (np.asarray(values[name]) for name in ("mean", "var", "count"))
    for name, array in (("mean", mean), ("var", var), ("count", count)):
        if array.dtype.kind not in "fiu" or not np.isfinite(array).all():
            raise ValueError(f"{source}: its {name!r} is not finite numbers ({values[name]!r:.80}).")
    if mean.shape != var.shape or (var < 0).any() or count.shape != () or count <= 0:
        raise ValueError(
            f"{source}: 'mean' and 'var' must have one shape (they have {mean.shape} and {var.shape}), 'var' be "
            f">= 0 and 'count' a number > 0 (it is {values['count']!r})."
        )
    return values


def check_settings(settings: dict[str, Any], source: str) -> dict[str, Any]:
    """Every key of :data:`SETTINGS` present and in range (booleans, positive finite clips and epsilon,
    ``gamma`` in [0, 1], ``norm_obs_keys`` ``None`` or a list of strings).

    :raises ValueError: naming ``source`` and the key
    """
    missing = [name for name in SETTINGS if name not in settings]
    if missing:
        raise ValueError(f"{source}: its settings lack the keys {missing}; write the file with write_vec_normalize.")

    def positive(value: Any) -> bool:
        return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0

    checks = {
        "norm_obs": lambda value: isinstance(value, bool),
        "norm_reward": lambda value: isinstance(value, bool),
        "clip_obs": positive,
        "clip_reward": positive,
        "epsilon": positive,
        "gamma": lambda value: isinstance(value, (int, float)) and not isinstance(value, bool) and 0 <= value <= 1,
        "norm_obs_keys": lambda value: (
            value is None or (isinstance(value, list) and all(isinstance(key, str) for key in value))
        ),
    }
    for name, check in checks.items():
        if not check(settings[name]):
            raise ValueError(f"{source}: its setting {name!r} is {settings[name]!r}, which VecNormalize cannot use.")
    return {name: settings[name] for name in SETTINGS}


def plain_path(pickle_path: str | pathlib.Path) -> pathlib.Path:
    """Where the plain form of a ``vecnormalize.pkl`` lives: ``vecnormalize.json`` beside it."""
    return pathlib.Path(pickle_path).with_suffix(".json")


def write_vec_normalize(env: VecNormalize, path: str | pathlib.Path) -> None:
    """Save ``env``'s settings and statistics (not its envs, nor the returns in progress) as JSON, atomically."""
    content = {
        FORMAT_KEY: FORMAT_VERSION,
        "settings": {name: getattr(env, name) for name in SETTINGS},
        "statistics": vec_normalize_statistics(env, returns=False),
    }
    write_atomically(path, "json", lambda target: pathlib.Path(target).write_text(json.dumps(content)))


def read_vec_normalize(path: str | pathlib.Path, venv: VecEnv) -> VecNormalize:
    """A ``VecNormalize`` around ``venv`` with the settings and statistics of :func:`write_vec_normalize`'s file.

    :raises ValueError: for a file that is not one, or statistics that do not fit ``venv``
    """
    content = parse_json(read_file_bytes(path, str(path)), str(path))
    if not isinstance(content, dict) or FORMAT_KEY not in content:
        raise ValueError(f"{path} is not a VecNormalize file written by sb3-maddpg (no {FORMAT_KEY!r} key).")
    for key in ("settings", "statistics"):
        if not isinstance(content.get(key), dict):
            raise ValueError(f"{path}: its key {key!r} is missing or not a JSON object.")
    settings = check_settings(content["settings"], str(path))
    env = VecNormalize(venv, **settings)
    set_vec_normalize_statistics(env, content["statistics"], source=str(path))
    return env


#: SB3's own loader (kept here, since :func:`plain_vec_normalize_loads` puts :func:`load_vec_normalize` in its place).
_UNPICKLING_LOAD = VecNormalize.load


def load_vec_normalize(load_path: str | pathlib.Path, venv: VecEnv, allow_pickle: bool | None = None) -> VecNormalize:
    """``VecNormalize.load``, safely: from the plain form beside ``load_path`` (:func:`plain_path`) when there
    is one, else from the pickle, with the opt-in only.

    :param load_path: a ``vecnormalize.pkl`` (or its ``.json``)
    :param venv: the env to wrap
    :param allow_pickle: whether the pickle may be unpickled (default: the environment variable)
    :raises PickleRequiredError: for a pickle without a plain form, without the opt-in
    """
    plain = plain_path(load_path)
    if plain.exists():
        return read_vec_normalize(plain, venv)
    if not pickle_allowed(allow_pickle):
        raise PickleRequiredError(
            f"{load_path} is a pickled VecNormalize with no plain form beside it ({plain.name}), and unpickling "
            "runs code stored in the file, so it is off by default. If you trust the file, opt in with "
            f"load_vec_normalize(..., allow_pickle=True), the environment variable {ALLOW_PICKLE_ENV_VAR}=1, or "
            "`sb3-maddpg ... --allow-pickle`; write_vec_normalize(env, path) then writes its plain form."
        )
    return _UNPICKLING_LOAD(str(load_path), venv)


def plain_vec_normalize_loads() -> AbstractContextManager:
    """Within it, ``VecNormalize.load`` is :func:`load_vec_normalize`: rl-zoo3's ``enjoy``, ``record_video``
    and ``train -i`` read a run's ``vecnormalize.json`` in place of its pickle (``sb3-maddpg`` runs them so)."""
    return mock.patch.object(VecNormalize, "load", staticmethod(load_vec_normalize))
