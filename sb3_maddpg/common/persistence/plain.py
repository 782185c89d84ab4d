"""Plain-data forms of the objects a saved model holds, so loading a file runs no code from it.

SB3 writes a model's attributes into the zip's ``data`` JSON and cloudpickles each one that JSON
cannot hold (spaces, schedules, the policy class, ``policy_kwargs``, ...). Unpickling such an
entry runs whatever code the file names. sb3-maddpg keeps SB3's entries (SB3's own tools still
read the file) and writes beside them, in the zip member :data:`MANIFEST_MEMBER`, a plain-data
form of each entry it can describe: tagged JSON (``{"__plain__": kind, ...}``) that
:func:`from_plain` rebuilds from numbers, strings and arrays, and from classes found by name in
an allowlist. Nothing in it is imported or called on the file's say-so except those classes.

An entry with no plain form (a lambda, a custom class outside the allowlist) is unpickled only
when the user opts in: ``allow_pickle=True`` in the API, the environment variable
:data:`ALLOW_PICKLE_ENV_VAR`, or ``--allow-pickle`` on the ``sb3-maddpg`` command line.
"""

from __future__ import annotations

import base64
import collections
import dataclasses
import enum
import functools
import importlib
import os
import types
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces

PLAIN = "__plain__"
#: The zip member holding the plain forms, the algorithm's name and the format version.
MANIFEST_MEMBER = "sb3_maddpg_plain.json"
FORMAT_VERSION = 1
ALLOW_PICKLE_ENV_VAR = "SB3_MADDPG_ALLOW_PICKLE"
#: Modules whose classes may be named by a file (besides the explicit allowlist): the package's own.
OWN_PACKAGE = "sb3_maddpg"
#: Value classes of optional packages, allowed by name so that nothing here imports them: rl-zoo3's
#: ``"lin_<x>"`` learning rates (its module is imported only when a file names the class).
OPTIONAL_STATE_CLASSES = frozenset({"rl_zoo3.utils:SimpleLinearSchedule"})


class NoPlainForm(TypeError):
    """The value has no plain-data form: only a pickle can store it."""


class PickleRequiredError(ValueError):
    """A file needs unpickling (its code would run) and the user has not opted in."""


# -- the class allowlist ---------------------------------------------------------------------------
_SAFE_CLASSES: dict[str, type] = {}
#: Classes restored from their attribute dict (``__new__`` then ``__dict__``, no ``__init__`` or
#: ``__setstate__`` runs): schedules and action noises, whose attributes are numbers and arrays.
_STATE_CLASSES: set[type] = set()


def class_name(cls: type) -> str:
    """The name a file stores for a class: ``module:qualname``."""
    return f"{cls.__module__}:{cls.__qualname__}"


def register_safe_class(cls: type, restore_state: bool = False, name: str | None = None) -> type:
    """Allow a class to be named by a saved file (a custom policy, buffer or activation class).

    :param cls: the class
    :param restore_state: also allow instances of it to be rebuilt from their attributes
        (``__dict__``), without calling ``__init__``; for small value objects such as schedules
    :param name: the ``module:qualname`` that files name it by, where that is not its own (a class that
        files of earlier versions name, and that is now ``cls``)
    :return: the class (so this works as a decorator)
    """
    _SAFE_CLASSES[name or class_name(cls)] = cls
    if restore_state:
        _STATE_CLASSES.add(cls)
    return cls


@functools.cache
def _register_defaults() -> None:
    """SB3's and torch's classes, allowed on first use (so that importing this module imports no more of them)."""
    from stable_baselines3.common import noise, utils
    from stable_baselines3.common.buffers import DictReplayBuffer, ReplayBuffer
    from stable_baselines3.common.type_aliases import TrainFreq, TrainFrequencyUnit

    for cls in (ReplayBuffer, DictReplayBuffer, TrainFreq, TrainFrequencyUnit, th.device):
        register_safe_class(cls)
    for cls in (utils.ConstantSchedule, utils.LinearSchedule, utils.FloatSchedule):
        register_safe_class(cls, restore_state=True)
    for cls in (noise.NormalActionNoise, noise.OrnsteinUhlenbeckActionNoise, noise.VectorizedActionNoise):
        register_safe_class(cls, restore_state=True)
    for module in (th.nn.modules.activation, th.optim):
        for value in vars(module).values():
            if isinstance(value, type) and issubclass(value, (th.nn.Module, th.optim.Optimizer)):
                register_safe_class(value)


def resolve_class(name: str) -> type:
    """The class a file names, from the allowlist or the package's own modules; never anything else.

    :raises ValueError: for a name outside the allowlist
    """
    _register_defaults()
    if name in _SAFE_CLASSES:
        return _SAFE_CLASSES[name]
    module, _, qualname = name.partition(":")
    if name in OPTIONAL_STATE_CLASSES and _import_optional(module) is not None:
        return register_safe_class(getattr(importlib.import_module(module), qualname), restore_state=True)
    if _is_own_module(module) and qualname and "<" not in qualname and _import_optional(module) is not None:
        value: Any = importlib.import_module(module)
        for part in qualname.split("."):  # own attributes only: no getattr, no module __getattr__
            value = vars(value).get(part) if isinstance(value, (type, types.ModuleType)) else None
        # Only a class defined where the name says: an attribute chain reaching an imported class
        # (``sb3_maddpg.common.persistence.model_files:zipfile.ZipFile``) names another module's class.
        if isinstance(value, type) and value.__module__ == module and value.__qualname__ == qualname:
            return value
    raise ValueError(
        f"The file names the class {name!r}, which is not on the allowlist of classes a file may name. "
        "If you trust it, call sb3_maddpg.common.persistence.register_safe_class(TheClass) before loading."
    )


def _import_optional(module: str) -> types.ModuleType | None:
    """The module, or ``None`` where it is not there (a module of another version, or an optional package)."""
    try:
        return importlib.import_module(module)
    except ImportError:
        return None


def _is_own_module(module: str) -> bool:
    """A module of this package, named in full (never its ``__main__``, which runs the command line)."""
    parts = module.split(".")
    return parts[0] == OWN_PACKAGE and "__main__" not in parts and all(part.isidentifier() for part in parts)


def _is_known_class(cls: type) -> bool:
    try:
        return resolve_class(class_name(cls)) is cls
    except (ValueError, ImportError):
        return False


# -- encoding --------------------------------------------------------------------------------------
def _array(array: np.ndarray) -> dict[str, Any]:
    if array.dtype.hasobject or array.dtype.kind == "V":
        raise NoPlainForm(f"an array of dtype {array.dtype} has no plain form")
    data = base64.b64encode(np.ascontiguousarray(array).tobytes()).decode()
    return {PLAIN: "ndarray", "dtype": array.dtype.str, "shape": list(array.shape), "data": data}


def _space(space: spaces.Space) -> dict[str, Any]:
    if isinstance(space, spaces.Box):
        return {PLAIN: "Box", "low": _array(space.low), "high": _array(space.high), "dtype": space.dtype.str}
    if isinstance(space, spaces.Discrete):
        return {PLAIN: "Discrete", "n": int(space.n), "start": int(space.start)}
    if isinstance(space, spaces.MultiDiscrete):
        return {PLAIN: "MultiDiscrete", "nvec": _array(space.nvec), "start": _array(space.start)}
    if isinstance(space, spaces.MultiBinary):
        return {PLAIN: "MultiBinary", "n": to_plain(space.n)}
    if isinstance(space, spaces.Dict):
        return {PLAIN: "DictSpace", "spaces": [[key, _space(sub)] for key, sub in space.spaces.items()]}
    if isinstance(space, spaces.Tuple):
        return {PLAIN: "TupleSpace", "spaces": [_space(sub) for sub in space.spaces]}
    raise NoPlainForm(f"the space {type(space).__name__} has no plain form")


def _module(module: th.nn.Module) -> dict[str, Any]:
    """A torch module has no general plain form; the package's observation encoder has one."""
    from sb3_maddpg.autoencoder.networks import LatentEncoder

    if type(module) is not LatentEncoder:
        raise NoPlainForm(f"the module {type(module).__qualname__} has no plain form")
    return {
        PLAIN: "LatentEncoder",
        "config": to_plain(module.encoder.config()),
        "frozen": module.frozen,
        "weights": to_plain(dict(module.encoder.state_dict())),
    }


def to_plain(value: Any) -> Any:
    """The plain-data (JSON) form of ``value``.

    :raises NoPlainForm: when ``value`` (or a part of it) can only be pickled
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)) and type(value) in (int, float):
        return value
    if isinstance(value, np.generic):
        return {PLAIN: "scalar", "value": _array(np.asarray(value))}
    if isinstance(value, np.ndarray):
        return _array(value)
    if isinstance(value, th.Tensor):
        return {PLAIN: "tensor", "value": _array(value.detach().cpu().numpy())}
    if isinstance(value, np.dtype):
        return {PLAIN: "dtype", "dtype": value.str}
    if isinstance(value, type) and issubclass(value, np.generic):
        return {PLAIN: "scalar_type", "dtype": np.dtype(value).str}
    if isinstance(value, th.device):
        return {PLAIN: "device", "device": str(value)}
    if isinstance(value, spaces.Space):
        return _space(value)
    if isinstance(value, enum.Enum):
        if not _is_known_class(type(value)):
            raise NoPlainForm(f"the enum {type(value).__name__} is not on the allowlist")
        return {PLAIN: "enum", "class": class_name(type(value)), "value": to_plain(value.value)}
    if isinstance(value, type):
        if not _is_known_class(value):
            raise NoPlainForm(f"the class {value.__qualname__} is not on the allowlist")
        return {PLAIN: "class", "class": class_name(value)}
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # a named tuple (SB3's TrainFreq)
        if not _is_known_class(type(value)):
            raise NoPlainForm(f"the named tuple {type(value).__name__} is not on the allowlist")
        return {PLAIN: "namedtuple", "class": class_name(type(value)), "items": [to_plain(v) for v in value]}
    if isinstance(value, collections.deque):
        return {PLAIN: "deque", "maxlen": value.maxlen, "items": [to_plain(v) for v in value]}
    if isinstance(value, (list, tuple)):
        return {PLAIN: type(value).__name__, "items": [to_plain(v) for v in value]}
    if isinstance(value, dict):
        return {PLAIN: "dict", "items": [[to_plain(k), to_plain(v)] for k, v in value.items()]}
    if dataclasses.is_dataclass(value) and _is_known_class(type(value)):
        fields = {field.name: to_plain(getattr(value, field.name)) for field in dataclasses.fields(value)}
        return {PLAIN: "dataclass", "class": class_name(type(value)), "fields": fields}
    if isinstance(value, th.nn.Module):
        return _module(value)
    if isinstance(value, functools.partial) and isinstance(value.func, type):  # activation_fn=partial(nn.ELU, 0.5)
        return {
            PLAIN: "partial",
            "func": to_plain(value.func),
            "args": to_plain(value.args),
            "keywords": to_plain(value.keywords),
        }
    _register_defaults()
    if type(value) in _STATE_CLASSES or class_name(type(value)) in OPTIONAL_STATE_CLASSES:
        return {PLAIN: "object", "class": class_name(type(value)), "state": to_plain(dict(vars(value)))}
    raise NoPlainForm(f"{type(value).__module__}.{type(value).__qualname__} has no plain form")


# -- decoding --------------------------------------------------------------------------------------
def _from_array(item: Mapping[str, Any]) -> np.ndarray:
    dtype = np.dtype(item["dtype"])
    if dtype.hasobject:
        raise ValueError("an object array in a plain form")
    raw = base64.b64decode(item["data"])
    return np.frombuffer(raw, dtype=dtype).reshape(item["shape"]).copy()


def _class_of_kind(name: str, base: type) -> type:
    cls = resolve_class(name)
    if not issubclass(cls, base):
        raise ValueError(f"The file names {name!r} where a {base.__name__} class belongs.")
    return cls


def _state_class(name: str) -> type:
    cls = resolve_class(name)
    if cls not in _STATE_CLASSES:
        raise ValueError(f"The file asks to rebuild an instance of {name!r}, which is not a plain value class.")
    return cls


def _latent_encoder_from_plain(item: dict) -> Any:
    from sb3_maddpg.autoencoder.networks import LatentEncoder

    return LatentEncoder(**from_plain(item["config"]), frozen=item["frozen"], weights=from_plain(item["weights"]))


def _dataclass_from_plain(item: dict) -> Any:
    cls = resolve_class(item["class"])
    if not dataclasses.is_dataclass(cls):
        raise ValueError(f"{item['class']!r} is not a dataclass")
    return cls(**{name: from_plain(v) for name, v in item["fields"].items()})


def _object_from_plain(item: dict) -> Any:
    cls = _state_class(item["class"])
    value = cls.__new__(cls)
    vars(value).update(from_plain(item["state"]))
    return value


def _partial_from_plain(item: dict) -> functools.partial:
    module = _class_of_kind(item["func"]["class"], th.nn.Module)
    return functools.partial(module, *from_plain(item["args"]), **from_plain(item["keywords"]))


#: How each plain form is rebuilt; only these constructors (and the allowlisted classes) run.
_FROM_PLAIN: dict[str, Callable[[dict], Any]] = {
    "ndarray": _from_array,
    "scalar": lambda item: _from_array(item["value"])[()],
    "tensor": lambda item: th.from_numpy(_from_array(item["value"])),
    "dtype": lambda item: np.dtype(item["dtype"]),
    "scalar_type": lambda item: np.dtype(item["dtype"]).type,
    "device": lambda item: th.device(item["device"]),
    "Box": lambda item: spaces.Box(
        low=_from_array(item["low"]), high=_from_array(item["high"]), dtype=np.dtype(item["dtype"])
    ),
    "Discrete": lambda item: spaces.Discrete(item["n"], start=item["start"]),
    "MultiDiscrete": lambda item: spaces.MultiDiscrete(_from_array(item["nvec"]), start=_from_array(item["start"])),
    "MultiBinary": lambda item: spaces.MultiBinary(from_plain(item["n"])),
    "DictSpace": lambda item: spaces.Dict({key: from_plain(sub) for key, sub in item["spaces"]}),
    "TupleSpace": lambda item: spaces.Tuple([from_plain(sub) for sub in item["spaces"]]),
    "enum": lambda item: _class_of_kind(item["class"], enum.Enum)(from_plain(item["value"])),
    "class": lambda item: resolve_class(item["class"]),
    "namedtuple": lambda item: _class_of_kind(item["class"], tuple)(*[from_plain(v) for v in item["items"]]),
    "partial": _partial_from_plain,
    "deque": lambda item: collections.deque([from_plain(v) for v in item["items"]], maxlen=item["maxlen"]),
    "list": lambda item: [from_plain(v) for v in item["items"]],
    "tuple": lambda item: tuple(from_plain(v) for v in item["items"]),
    "dict": lambda item: {from_plain(k): from_plain(v) for k, v in item["items"]},
    "dataclass": _dataclass_from_plain,
    "object": _object_from_plain,
    "LatentEncoder": _latent_encoder_from_plain,
}


def from_plain(item: Any) -> Any:
    """Rebuild a value from its plain form (see :func:`to_plain`); runs no code named by the data
    except the constructors of allowlisted classes.

    :raises ValueError: for a malformed item or a class outside the allowlist
    """
    if not isinstance(item, dict):
        return item
    kind = item.get(PLAIN)
    if not isinstance(kind, str) or kind not in _FROM_PLAIN:
        raise ValueError(f"Unknown plain form {kind!r} (a file from a newer sb3-maddpg, or a corrupt one).")
    return _FROM_PLAIN[kind](item)


# -- the opt-in ---------------------------------------------------------------------------------------
def pickle_allowed(allow_pickle: bool | None) -> bool:
    """The opt-in: ``allow_pickle`` when given, else the environment variable :data:`ALLOW_PICKLE_ENV_VAR`.

    :raises ValueError: for anything but ``True``, ``False`` or ``None`` (``bool("false")`` is true)
    """
    if allow_pickle is not None and not isinstance(allow_pickle, bool):
        raise ValueError(
            f"allow_pickle={allow_pickle!r} is not valid: True, False or None (None: the environment variable "
            f"{ALLOW_PICKLE_ENV_VAR})."
        )
    if allow_pickle is not None:
        return allow_pickle
    return os.environ.get(ALLOW_PICKLE_ENV_VAR, "").strip().lower() in ("1", "true", "yes")


def opt_in_hint(loader: str) -> str:
    return (
        f"Unpickling runs code stored in the file, so it is off by default. If you trust the file (you saved it "
        f"yourself, or with sb3-maddpg before plain forms existed), opt in with {loader}(..., allow_pickle=True), "
        f"the environment variable {ALLOW_PICKLE_ENV_VAR}=1, or `sb3-maddpg ... --allow-pickle`; saving it again "
        "then writes the plain forms."
    )
