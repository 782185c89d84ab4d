"""The state of a :class:`~sb3_maddpg.common.vec_env.BatchedVecEnv` in plain data: what a checkpoint holds
of a run on batched envs, so that it resumes exactly.

A batched env steps as a function of its actions and of the state its objects hold: arrays
(positions, velocities, messages, goals, colours, step counters, metric sums), numbers and the
NumPy generators of its worlds. :func:`batched_env_state` walks the VecEnv's attributes (its
per-world episode returns and lengths, its pending seeds and reset infos) and the batch's, down
through every object of this package's classes, dicts, lists and tuples, and keeps each such value
(generators as their states); objects of other packages (spaces, mpe2's envs, Monitor's writer)
hold none of the state the batch steps with and are left out. :func:`restore_batched_env_state`
writes the values back into an env made with the same id, options and number of worlds: arrays in
place (so views of them, such as the particle world's complex positions, stay views), generators
by their states, the rest by assignment. It refuses a state of another env kind, number of worlds
or options (:class:`StateMismatch`) before it changes anything.

Only :func:`~sb3_maddpg.common.persistence.plain.to_plain` forms are stored, so reading a
checkpoint runs no code from it.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_maddpg.common.persistence import episodes
from sb3_maddpg.common.persistence.plain import NoPlainForm, class_name, from_plain, to_plain
from sb3_maddpg.common.vec_env import BatchedVecEnv

#: The classes whose objects' attributes are walked: this package's (the envs are ``sb3_maddpg.envs``).
OWN_MODULES = "sb3_maddpg."
#: VecEnv attributes that are no part of its future: Monitor's wall-clock start, the actions of a step in flight.
NOT_STATE = frozenset({"_t_start", "_actions", "_results_writer"})
_MAX_DEPTH = 12
_GENERATORS = (np.random.Generator, np.random.RandomState)
_MISSING = object()


class StateMismatch(ValueError):
    """A batched env state that cannot be applied to this env (another env, number of worlds or options)."""


def _plain_options(options: Any) -> Any:
    """The options in plain data, with sorted keys, for comparison (their ``repr`` where they have no plain form)."""
    try:
        return to_plain(dict(sorted(options.items())) if isinstance(options, dict) else options)
    except NoPlainForm:
        return repr(options)


def identity(venv: BatchedVecEnv) -> dict[str, Any]:
    """What a state must have been taken from to apply: the batch's class, the number of worlds, the team
    reward, and the id and keywords the VecEnv was made with (``None`` when it was not made by ``make_vec_env``)."""
    return {
        "batch": class_name(type(venv.batch)),
        "n_envs": int(venv.num_envs),
        "team_reward": venv.team_reward,
        "made_with": _plain_options(venv.made_with),
    }


# -- taking the state ----------------------------------------------------------------------------------
def _capture(value: Any, seen: set[int], depth: int) -> dict[str, Any] | None:
    """The node of ``value``: ``{"array"}``, ``{"generator"}``, ``{"value"}``, or a container of nodes;
    ``None`` for what holds no state of ours."""
    if isinstance(value, np.ndarray):
        return None if value.dtype.hasobject else {"array": value.copy()}
    if isinstance(value, _GENERATORS):
        return {"generator": type(value).__name__, "state": episodes.generator_state(value)}
    if value is None or isinstance(value, (bool, int, float, str, np.generic)):
        return {"value": value}
    if depth > _MAX_DEPTH or id(value) in seen:
        return None
    seen.add(id(value))
    if isinstance(value, dict):
        items = [(key, _capture(item, seen, depth + 1)) for key, item in value.items() if isinstance(key, (str, int))]
        return {"dict": [[key, node] for key, node in items if node is not None]}
    if isinstance(value, (list, tuple)) and not hasattr(value, "_fields"):
        return {type(value).__name__: [_capture(item, seen, depth + 1) for item in value]}
    if type(value).__module__.startswith(OWN_MODULES) and hasattr(value, "__dict__"):
        attributes = [(name, _capture(item, seen, depth + 1)) for name, item in vars(value).items()]
        return {
            "object": class_name(type(value)),
            "attributes": [[n, node] for n, node in attributes if node is not None],
        }
    return None


def batched_env_state(venv: BatchedVecEnv) -> dict[str, Any]:
    """Everything that determines the future of ``venv`` (and of its batch), in plain data.

    :param venv: the batched VecEnv
    :return: ``{"identity": ..., "state": ...}``, JSON-ready
    """
    seen = {id(venv)}
    attributes = [(name, _capture(v, seen, 1)) for name, v in vars(venv).items() if name not in NOT_STATE]
    state = {"object": class_name(type(venv)), "attributes": [[n, node] for n, node in attributes if node is not None]}
    return {"identity": identity(venv), "state": to_plain(state)}


# -- applying it ---------------------------------------------------------------------------------------
def _same(current: Any, value: Any) -> bool:
    if current is value:
        return True
    if type(current) is not type(value) or isinstance(value, np.ndarray):
        return False
    try:
        return bool(current == value)
    except (ValueError, TypeError):  # a tuple of arrays
        return False


def _apply_array(saved: np.ndarray, current: Any, written: set[int]) -> Any:
    """Copy into ``current`` where it has the saved shape and dtype (keeping views of it), else a new array."""
    if not (isinstance(current, np.ndarray) and current.shape == saved.shape and current.dtype == saved.dtype):
        return saved
    if current.tobytes() == saved.tobytes():
        return current
    if id(current) in written or not current.flags.writeable:
        return saved  # aliased here to an array written already, where the saved env had two
    current[...] = saved
    written.add(id(current))
    return current


def _apply_object(node: dict[str, Any], current: Any, written: set[int], path: str) -> Any:
    if current is _MISSING or class_name(type(current)) != node["object"]:
        raise StateMismatch(f"{path} is a {type(current).__qualname__}, the saved env's a {node['object']}")
    for name, child in node["attributes"]:
        value = getattr(current, name, _MISSING)
        restored = _apply(child, value, written, f"{path}.{name}")
        if not _same(value, restored):
            try:
                setattr(current, name, restored)
            except (AttributeError, TypeError) as error:  # a frozen dataclass, a read-only property
                raise StateMismatch(f"{path}.{name} differs from the saved env's and cannot be set ({error})") from None
    return current


def _apply_dict(items: list, current: Any, written: set[int], path: str) -> dict:
    target = current if isinstance(current, dict) else {}
    keys = {key for key, _ in items}
    for key in [k for k in target if isinstance(k, (str, int)) and k not in keys]:
        del target[key]  # the saved env had no such entry (a cache of another state)
    for key, child in items:
        value = target.get(key, _MISSING)
        restored = _apply(child, value, written, f"{path}[{key!r}]")
        if not _same(value, restored):
            target[key] = restored
    return target


def _apply_sequence(nodes: list, current: Any, written: set[int], path: str, kind: type) -> Any:
    items = list(current) if isinstance(current, kind) and len(current) == len(nodes) else [_MISSING] * len(nodes)
    restored = [
        item if node is None else _apply(node, item, written, f"{path}[{i}]")
        for i, (node, item) in enumerate(zip(nodes, items, strict=True))
    ]
    if any(item is _MISSING for item in restored):
        raise StateMismatch(f"{path} has another length than the saved env's ({len(nodes)})")
    if kind is list and isinstance(current, list) and len(current) == len(nodes):
        current[:] = restored
        return current
    unchanged = isinstance(current, kind) and all(a is b for a, b in zip(restored, items, strict=True))
    return current if unchanged else kind(restored)


def _apply(node: dict[str, Any], current: Any, written: set[int], path: str) -> Any:
    """Write the saved ``node`` into ``current``; return the value the attribute or entry must hold."""
    if "array" in node:
        return _apply_array(node["array"], current, written)
    if "generator" in node:
        if type(current).__name__ != node["generator"]:
            raise StateMismatch(f"{path} is not a NumPy {node['generator']}")
        episodes.set_generator_state(current, node["state"])
        return current
    if "value" in node:
        return node["value"]
    if "dict" in node:
        return _apply_dict(node["dict"], current, written, path)
    if "object" in node:
        return _apply_object(node, current, written, path)
    kind = list if "list" in node else tuple
    return _apply_sequence(node[kind.__name__], current, written, path, kind)


def restore_batched_env_state(venv: BatchedVecEnv, saved: dict[str, Any]) -> None:
    """Bring ``venv`` to the state of :func:`batched_env_state`.

    :param venv: a batched VecEnv made as the saved one (same id, options and number of worlds)
    :param saved: what :func:`batched_env_state` returned
    :raises StateMismatch: when the state was taken from another kind of env, number of worlds or
        options (checked before anything changes), or does not fit the env's objects
    """
    expected, found = saved["identity"], identity(venv)
    for key, what in (("batch", "env"), ("n_envs", "number of worlds"), ("team_reward", "team reward")):
        if expected[key] != found[key]:
            raise StateMismatch(f"the checkpoint's {what} is {expected[key]!r}, this env's {found[key]!r}")
    if (
        expected["made_with"] is not None
        and found["made_with"] is not None
        and expected["made_with"] != found["made_with"]
    ):
        raise StateMismatch(
            f"the checkpoint's env was made with {from_plain(expected['made_with'])}, "
            f"this one with {from_plain(found['made_with'])}"
        )
    _apply_object(from_plain(saved["state"]), venv, set(), "env")


def batch_observations(venv: BatchedVecEnv) -> np.ndarray | None:
    """The observations of the batch's current state, where the batch can tell them (``observe()``), else ``None``."""
    observe = getattr(venv.batch, "observe", None)
    return None if observe is None else np.asarray(observe())


def restore_batched_env(model: BaseAlgorithm, saved: dict[str, Any] | None) -> None:
    """Bring a resumed model's batched VecEnv to its checkpointed state, consistently with the model's last
    observation; warn where it cannot be (the envs then start new episodes).

    :param model: the model, loaded onto a fresh batched VecEnv
    :param saved: the checkpoint's :func:`batched_env_state` (``None``: it was saved with single envs)
    """
    venv = episodes.base_vec_env(model.get_env())
    if saved is None:
        episodes.start_new_episodes(
            model,
            "The checkpoint holds no state of a batched VecEnv (saved with single envs, or by an older sb3-maddpg)",
            5,
        )
        return
    venv.reset()  # the fresh env's objects take the shapes of a running one; the state then overwrites them
    try:
        restore_batched_env_state(venv, saved)
    except StateMismatch as error:
        why = f"The checkpoint's batched env state cannot be applied to this env: {error}"
        episodes.start_new_episodes(model, why, 5)
        return
    obs = batch_observations(venv)
    if obs is not None and not np.array_equal(obs, episodes.expected_obs(model)):
        warnings.warn(
            "The batched env, restored, does not show the model's last observation (a batch whose state lies "
            "outside the objects it keeps): the resumed run goes on from the env's state, but is not bit-identical.",
            stacklevel=4,
        )
        for i in range(venv.num_envs):
            episodes.show_last_obs(model, i, obs[i])
