"""Replay-buffer files: only the filled rows, compressed where it pays, and checked before they are unpacked.

A buffer is written as a ``.npz`` archive: one ``.npy`` member per array and a JSON member of
plain metadata (the class by name, its spaces, sizes and counters). Only the rows written so far
are stored (a checkpoint early in a run of a 1,000,000-transition buffer holds a few thousand), and
a member is deflated when a sample of it shrinks by :data:`COMPRESS_BELOW` or more (flags, rewards
and padded observations do; float observations mostly do not).

Reading checks the file against itself before any array is unpacked: the counters (``pos``,
``full``, ``buffer_size``, ``n_envs``) are integers and booleans in range, and each member's
``.npy`` header matches the array a buffer of the file's class, spaces and options holds (a buffer
of that class built for one transition tells the arrays, dtypes and trailing shapes, so an array a
subclass adds is covered too), with as many rows as the counters say. Then the values: floats
finite, sub-policy indices in range.
"""

from __future__ import annotations

import inspect
import io
import json
import math
import pathlib
import zipfile
import zlib
from collections.abc import Mapping
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.save_util import load_from_pkl

from sb3_maddpg.common.buffers import check_replay_buffer_fits
from sb3_maddpg.common.persistence.files import LIMITS, PathLike, parse_json, write_atomically
from sb3_maddpg.common.persistence.plain import (
    FORMAT_VERSION,
    NoPlainForm,
    PickleRequiredError,
    class_name,
    from_plain,
    opt_in_hint,
    pickle_allowed,
    resolve_class,
    to_plain,
)

#: The ``.npz`` member of a saved replay buffer that holds its plain metadata.
BUFFER_METADATA = "__sb3_maddpg_metadata__"
#: A member is deflated when a sample of it compresses to below this fraction of its size.
COMPRESS_BELOW = 0.8
_SAMPLE_BYTES = 1 << 20
#: Attributes the reference buffer (one transition, one env) cannot share with the file's.
_SIZED = ("buffer_size", "n_envs", "pos", "full", "device")


def _fail(source: str, problem: str) -> None:
    raise ValueError(f"{source} is not a replay buffer this package can load: {problem}.")


def reference_buffer(buffer_class: type[ReplayBuffer], attributes: Mapping[str, Any]) -> ReplayBuffer:
    """A buffer of ``buffer_class`` for one transition of one env, built from ``attributes`` (a buffer's
    own, or a file's): its arrays say which arrays, dtypes and trailing shapes the buffer holds.

    :raises TypeError: when the class's constructor cannot be fed from ``attributes``
    """
    kwargs: dict[str, Any] = {"buffer_size": 1, "n_envs": 1, "device": "cpu"}
    for name, parameter in inspect.signature(buffer_class.__init__).parameters.items():
        if name not in kwargs and name in attributes and parameter.kind is parameter.POSITIONAL_OR_KEYWORD:
            kwargs[name] = attributes[name]
    return buffer_class(**kwargs)


def row_arrays(reference: ReplayBuffer) -> dict[str, np.ndarray]:
    """The arrays of ``reference`` that hold one row per stored transition (its storage)."""
    return {
        name: value
        for name, value in vars(reference).items()
        if isinstance(value, np.ndarray) and value.shape[:2] == (reference.buffer_size, reference.n_envs)
    }


def filled_rows(buffer_size: int, pos: int, full: bool, optimize_memory_usage: bool) -> int:
    """The rows a file must keep: all once the buffer is full, else those written (one more with
    ``optimize_memory_usage``, where the next observation of the last step sits in the next row)."""
    if full:
        return buffer_size
    return min(pos + int(bool(optimize_memory_usage)), buffer_size)


def stored_rows(buffer: ReplayBuffer) -> int:
    """:func:`filled_rows` of ``buffer``."""
    return filled_rows(buffer.buffer_size, buffer.pos, buffer.full, buffer.optimize_memory_usage)


def _worth_compressing(array: np.ndarray) -> bool:
    flat = array.reshape(-1)
    sample = flat[: max(_SAMPLE_BYTES // max(array.itemsize, 1), 1)].tobytes()
    return len(sample) > 0 and len(zlib.compress(sample, 1)) < COMPRESS_BELOW * len(sample)


def write_buffer_file(file: Any, buffer: ReplayBuffer, metadata: dict[str, Any]) -> None:
    """Write ``buffer``'s arrays (the filled rows of its storage) and ``metadata`` as a ``.npz`` archive.

    :param file: a binary file object
    :param buffer: the buffer
    :param metadata: its plain metadata (``stored_rows`` and ``row_arrays`` are added here)
    """
    arrays = {name: value for name, value in vars(buffer).items() if isinstance(value, np.ndarray)}
    try:
        storage = set(row_arrays(reference_buffer(type(buffer), vars(buffer))))
    except Exception:  # a custom class that cannot be rebuilt from its attributes: keep every row
        storage = set()
    if storage and storage <= set(arrays):
        rows = stored_rows(buffer)
        arrays.update({name: arrays[name][:rows] for name in storage})
        metadata = {**metadata, "stored_rows": rows, "row_arrays": sorted(storage)}
    with zipfile.ZipFile(file, "w", allowZip64=True) as archive:
        archive.writestr(BUFFER_METADATA + ".npy", _npy_bytes(np.array(json.dumps(metadata))))
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED if _worth_compressing(array) else zipfile.ZIP_STORED
            with archive.open(info, "w", force_zip64=True) as member:
                np.lib.format.write_array(member, np.ascontiguousarray(array), allow_pickle=False)


def _npy_bytes(array: np.ndarray) -> bytes:
    out = io.BytesIO()
    np.lib.format.write_array(out, array, allow_pickle=False)
    return out.getvalue()


# -- reading -------------------------------------------------------------------------------------------
def _check_counters(attributes: Mapping[str, Any], source: str) -> None:
    """``buffer_size``, ``n_envs``, ``pos`` and ``full``: integers and a boolean, in range."""
    for name in ("buffer_size", "n_envs"):
        value = attributes.get(name)
        if not (type(value) is int and value >= 1):
            _fail(source, f"its {name} is {value!r}, where an integer >= 1 belongs")
    pos, full = attributes.get("pos"), attributes.get("full")
    if type(full) is not bool:
        _fail(source, f"its full is {full!r}, where True or False belongs")
    if not (type(pos) is int and 0 <= pos < attributes["buffer_size"]):
        _fail(source, f"its pos is {pos!r}, where an integer in [0, buffer_size={attributes['buffer_size']}) belongs")


def _header(archive: zipfile.ZipFile, member: str) -> tuple[tuple[int, ...], np.dtype]:
    with archive.open(member) as file:
        version = np.lib.format.read_magic(file)
        read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
        shape, _, dtype = read(file)
    return tuple(shape), dtype


def expected_arrays(
    buffer_class: type[ReplayBuffer], attributes: Mapping[str, Any], metadata: Mapping[str, Any], source: str
) -> tuple[dict[str, tuple[tuple[int, ...], np.dtype]], ReplayBuffer]:
    """The shape and dtype each storage array of the file must have, from its class, spaces and counters."""
    _check_counters(attributes, source)
    try:
        reference = reference_buffer(buffer_class, attributes)
    except Exception as error:  # the file's spaces or options that its class refuses
        _fail(source, f"its class {buffer_class.__name__} cannot be built from its metadata ({error})")
    size, n_envs = attributes["buffer_size"], attributes["n_envs"]
    rows = metadata.get("stored_rows", size)
    filled = filled_rows(size, attributes["pos"], attributes["full"], attributes.get("optimize_memory_usage", False))
    if "stored_rows" in metadata and rows != filled:
        _fail(
            source, f"it stores {rows!r} rows, but pos={attributes['pos']} and full={attributes['full']} say {filled}"
        )
    expected = {name: ((rows, n_envs, *array.shape[2:]), array.dtype) for name, array in row_arrays(reference).items()}
    return expected, reference


def read_buffer_arrays(
    archive: zipfile.ZipFile, buffer_class: type[ReplayBuffer], attributes: dict[str, Any], metadata: dict, source: str
) -> tuple[dict[str, np.ndarray], ReplayBuffer]:
    """The arrays of a buffer file, each checked by its ``.npy`` header before it is unpacked, the storage
    grown back to ``buffer_size`` rows; and the reference buffer they were checked against."""
    expected, reference = expected_arrays(buffer_class, attributes, metadata, source)
    members = {name[: -len(".npy")]: name for name in archive.namelist() if name.endswith(".npy")}
    members.pop(BUFFER_METADATA, None)
    for name in getattr(buffer_class, "retired_attributes", ()):  # kept by earlier versions only: not read
        members.pop(name, None)
    missing = sorted(set(expected) - set(members))
    if missing:
        _fail(source, f"it lacks the arrays {missing} that a {buffer_class.__name__} of its options holds")
    # Besides its storage, an array may stand only where the class keeps an optional array (``None`` until used).
    own = vars(reference)
    unknown = [name for name in members if name not in expected and not (name in own and own[name] is None)]
    unknown += sorted(set(attributes) - set(own))
    if unknown:
        _fail(source, f"it holds {sorted(unknown)}, which a {buffer_class.__name__} does not have")
    headers = {name: _header(archive, member) for name, member in members.items()}
    total = sum(math.prod(shape) * dtype.itemsize for shape, dtype in headers.values())
    if total > LIMITS.max_buffer_bytes:
        _fail(
            source,
            f"its arrays unpack to {total:,} bytes, above the limit of {LIMITS.max_buffer_bytes:,} "
            "(sb3_maddpg.common.persistence.LIMITS.max_buffer_bytes)",
        )
    for name, (shape, dtype) in headers.items():
        if dtype.hasobject:
            _fail(source, f"its array {name!r} holds Python objects")
        if name in expected and (shape, dtype) != expected[name]:
            want_shape, want_dtype = expected[name]
            _fail(
                source,
                f"its array {name!r} has shape {shape} and dtype {dtype}, where the metadata and spaces "
                f"say shape {want_shape} and dtype {want_dtype}",
            )
    arrays = {}
    for name, member in members.items():
        with archive.open(member) as file:
            arrays[name] = np.lib.format.read_array(file, allow_pickle=False)
    size = attributes["buffer_size"]
    for name in expected:
        if arrays[name].shape[0] != size:  # only the filled rows were stored: the rest are zeros, as new
            grown = np.zeros((size, *arrays[name].shape[1:]), dtype=arrays[name].dtype)
            grown[: arrays[name].shape[0]] = arrays[name]
            arrays[name] = grown
    check_buffer_values(arrays, attributes, reference, source)
    return arrays, reference


#: Storage arrays of flags: 0 or 1 only.
FLAG_ARRAYS = ("dones", "timeouts", "agent_dones")


def _all_finite(array: np.ndarray) -> bool:
    # One reduction first (no temporary the size of the array); a NaN or inf anywhere makes it non-finite.
    return bool(np.isfinite(array.sum(dtype=np.float64))) or bool(np.isfinite(array).all())


def check_buffer_values(
    arrays: Mapping[str, np.ndarray], attributes: Mapping[str, Any], reference: ReplayBuffer, source: str
) -> None:
    """Floats finite, flags 0 or 1, sub-policy indices in range, and the sizes the metadata states
    (``obs_shape``, ``action_dim``, ``n_agents``, ...) those of a buffer built from its spaces and options.

    :raises ValueError: naming the file and the array or attribute
    """
    for name, value in vars(reference).items():
        plain = value is None or isinstance(value, (bool, int, float, str, tuple))
        if plain and name not in _SIZED and name in attributes and attributes[name] != value:
            _fail(source, f"its {name} is {attributes[name]!r}, but its spaces and options give {value!r}")
    for name, array in arrays.items():
        if array.dtype.kind in "fc" and not _all_finite(array):
            _fail(source, f"its array {name!r} holds NaN or inf")
        if name in FLAG_ARRAYS and array.size and not np.isin(array, (0, 1)).all():
            _fail(source, f"its array {name!r} holds values other than 0 and 1")
    sub_policies, n_sub = arrays.get("sub_policies"), attributes.get("n_sub_policies", 1)
    if sub_policies is not None and sub_policies.size and not (sub_policies.min() >= 0 and sub_policies.max() < n_sub):
        _fail(source, f"its array 'sub_policies' holds indices outside [0, n_sub_policies={n_sub})")


def read_buffer_file(file: Any, source: str) -> tuple[ReplayBuffer, dict[str, Any]]:
    """A buffer from :func:`write_buffer_file`'s archive, checked (see the module) and running no code from it.

    :param file: a binary file object at the archive's start
    :param source: what messages call the file
    :return: the buffer and its metadata
    :raises ValueError: naming the file and what is wrong with it
    """
    try:
        with zipfile.ZipFile(file) as archive:
            member = f"{BUFFER_METADATA}.npy"
            if member not in archive.namelist():
                _fail(source, "it has no metadata member")
            shape, dtype = _header(archive, member)
            if shape != () or dtype.kind != "U" or dtype.itemsize > 4 * LIMITS.max_json_bytes:
                _fail(source, f"its metadata is an array of shape {shape} and dtype {dtype}, not a JSON string")
            with archive.open(member) as metadata_file:
                text = np.lib.format.read_array(metadata_file, allow_pickle=False).item()
            metadata = parse_json(text, f"{source} (its metadata)")
            if not isinstance(metadata, dict) or not isinstance(metadata.get("attributes"), dict):
                _fail(source, "its metadata is not a JSON object with the buffer's attributes")
            buffer_class = resolve_class(str(metadata.get("class")))
            if not issubclass(buffer_class, ReplayBuffer):
                _fail(source, f"it names {metadata['class']!r}, which is not a replay buffer class")
            retired = getattr(buffer_class, "retired_attributes", ())
            attributes = {
                name: from_plain(value) for name, value in metadata["attributes"].items() if name not in retired
            }
            arrays, _ = read_buffer_arrays(archive, buffer_class, attributes, metadata, source)
    except (zipfile.BadZipFile, EOFError, OSError, KeyError, TypeError) as error:
        raise ValueError(f"{source} is not a readable replay buffer (truncated or corrupt: {error}).") from error
    buffer = buffer_class.__new__(buffer_class)
    vars(buffer).update(attributes)
    vars(buffer).update(arrays)
    return buffer, metadata


# -- writing and reading a model's buffer --------------------------------------------------------------
def write_replay_buffer(buffer: ReplayBuffer, path: PathLike, num_timesteps: int | None = None) -> None:
    """Save a replay buffer as a ``.npz`` of its filled rows (see this module) and plain metadata, atomically,
    under SB3's path convention (``.pkl`` added when the path has none), so SB3's and rl-zoo3's file names work.

    :param buffer: the buffer
    :param path: the destination
    :param num_timesteps: the model's step count, recorded so that a buffer is matched to its model
    """
    if buffer is None:  # a model made or loaded without an env makes its buffer when it is given one
        raise ValueError(
            "This model has no replay buffer to save: it was made or loaded without an env. Give it one "
            "(model.set_env(env) and learn, or load(..., env=env)) before save_replay_buffer."
        )
    arrays = {name for name, value in vars(buffer).items() if isinstance(value, np.ndarray)}
    try:
        attributes = {name: to_plain(value) for name, value in vars(buffer).items() if name not in arrays}
    except NoPlainForm as error:
        raise ValueError(
            f"The replay buffer's attributes have no plain form ({error}); save it with "
            "stable_baselines3.common.save_util.save_to_pkl if you accept that loading it will need allow_pickle=True."
        ) from None
    metadata = {
        "format_version": FORMAT_VERSION,
        "class": class_name(type(buffer)),
        "num_timesteps": num_timesteps,
        "attributes": attributes,
    }

    def write(target: PathLike) -> None:
        file = target if isinstance(target, io.BufferedIOBase) else open(target, "wb")  # noqa: SIM115
        try:
            write_buffer_file(file, buffer, metadata)
        finally:
            if file is not target:
                file.close()

    write_atomically(path, "pkl", write)


def _buffer_path(path: PathLike) -> PathLike:
    if isinstance(path, io.BufferedIOBase):
        return path
    path = pathlib.Path(path)
    if not path.exists() and not path.suffix and path.with_suffix(".pkl").exists():
        return path.with_suffix(".pkl")
    if not path.exists():
        raise FileNotFoundError(f"No replay buffer at {path}.")
    return path


def read_replay_buffer(
    path: PathLike, allow_pickle: bool | None = None, loader: str = "load_replay_buffer"
) -> tuple[ReplayBuffer, dict[str, Any]]:
    """Load a replay buffer written by :func:`write_replay_buffer`, running no code from the file.

    A ``.npz`` buffer is checked against its own metadata before any array is unpacked (:func:`read_buffer_file`);
    a pickled buffer (SB3's format, and sb3-maddpg's before this one) is unpickled only with the opt-in.

    :return: the buffer and its metadata (empty for a pickled buffer)
    :raises PickleRequiredError: for a pickled buffer without the opt-in
    """
    path = _buffer_path(path)
    file = path if isinstance(path, io.BufferedIOBase) else open(path, "rb")  # noqa: SIM115
    try:
        start = file.tell()
        is_npz = file.read(4) == b"PK\x03\x04"
        file.seek(start)
        if not is_npz:
            if not pickle_allowed(allow_pickle):
                raise PickleRequiredError(f"{path} is a pickled replay buffer. {opt_in_hint(loader)}")
            buffer = load_from_pkl(file)
            if not isinstance(buffer, ReplayBuffer):
                raise ValueError(f"{path} holds a {type(buffer).__name__}, not a replay buffer.")
            return buffer, {}
        buffer, metadata = read_buffer_file(file, "the replay buffer file" if file is path else str(path))
    finally:
        if file is not path:
            file.close()
    return buffer, metadata


def read_replay_buffer_into(
    model: BaseAlgorithm, path: PathLike, allow_pickle: bool | None = None, check_timesteps: bool = True
) -> None:
    """The body of ``load_replay_buffer``: read safely, check the fit, and install the buffer.

    :param model: the model the buffer goes into
    :param path: the file
    :param allow_pickle: the opt-in for pickled buffers
    :param check_timesteps: refuse a buffer saved at another step than the (trained) model's
    """
    loader = f"{type(model).__name__}.load_replay_buffer"
    source = "the replay buffer file" if isinstance(path, io.BufferedIOBase) else str(path)
    buffer, metadata = read_replay_buffer(path, allow_pickle, loader)
    saved_at = metadata.get("num_timesteps")
    if check_timesteps and saved_at is not None and model.num_timesteps > 0 and saved_at != model.num_timesteps:
        raise ValueError(
            f"{source} was saved at step {saved_at}, but this model is at step {model.num_timesteps}: they are not "
            "one checkpoint (rl-zoo3's -i loads whatever replay_buffer.pkl lies beside the model). Load the buffer "
            "saved with this model, resume with sb3_maddpg.common.persistence.resume (sb3-maddpg train --resume), "
            "or pass check_timesteps=False to use this buffer anyway."
        )
    check_replay_buffer_fits(buffer, model, source)
    buffer.device = model.device
    model.replay_buffer = buffer
