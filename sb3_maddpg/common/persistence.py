"""Saving and loading multi-agent models and replay buffers: atomic writes, no code run from a file
(see :mod:`~sb3_maddpg.common.safe_serialization`), and clear errors for files that do not fit."""

from __future__ import annotations

import contextlib
import io
import json
import os
import pathlib
import zipfile
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.save_util import load_from_pkl

from sb3_maddpg.common.buffer_files import read_buffer_file, write_buffer_file
from sb3_maddpg.common.buffers import check_replay_buffer_fits
from sb3_maddpg.common.data_entries import decode_entries, plain_forms
from sb3_maddpg.common.load_limits import parse_json, read_file_bytes, read_zip_members
from sb3_maddpg.common.safe_serialization import (
    FORMAT_VERSION,
    MANIFEST_MEMBER,
    NoPlainForm,
    PickleRequiredError,
    class_name,
    opt_in_hint,
    pickle_allowed,
    to_plain,
)
from sb3_maddpg.envs.joint_env import AgentSpec

PathLike = str | pathlib.Path | io.BufferedIOBase


def with_suffix(path: str | pathlib.Path, suffix: str) -> pathlib.Path:
    """The path SB3 writes to: ``suffix`` is added when the path has none."""
    path = pathlib.Path(path)
    return path if path.suffix else path.with_suffix(f".{suffix}")


def write_atomically(path: PathLike, suffix: str, write: Callable[[PathLike], None]) -> None:
    """Write through a temporary file in the same folder, then rename it into place.

    A crash mid-write leaves the previous file intact instead of a truncated one.

    :param path: the destination (a file object is written directly)
    :param suffix: the extension SB3 adds when the path has none (``"zip"``, ``"pkl"``)
    :param write: the writer, called with the temporary path
    """
    if isinstance(path, io.BufferedIOBase):
        write(path)
        return
    final = with_suffix(path, suffix)
    final.parent.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(final.parent, final.name)
    temporary = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    try:
        write(temporary)
        os.replace(temporary, final)
    finally:
        temporary.unlink(missing_ok=True)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def remove_stale_temporaries(folder: str | pathlib.Path, name: str = "*") -> list[pathlib.Path]:
    """Delete the temporaries that killed writes of :func:`write_atomically` left in ``folder``.

    A temporary is stale when the process that wrote it is gone; one of a live writer is kept.

    :param folder: the folder of the saved files
    :param name: only the temporaries of this file name (default: of every file)
    :return: the deleted paths
    """
    removed = []
    for temporary in pathlib.Path(folder).glob(f".{name}.*.tmp"):
        pid = temporary.name[: -len(".tmp")].rsplit(".", 1)[-1]
        if pid.isdigit() and int(pid) != os.getpid() and not _process_alive(int(pid)):
            temporary.unlink(missing_ok=True)
            removed.append(temporary)
    return removed


def model_file_name(path: PathLike) -> str:
    """What messages call a model file."""
    return "the model file" if isinstance(path, io.BufferedIOBase) else str(with_suffix(path, "zip"))


@contextlib.contextmanager
def _readable_model(name: str) -> Iterator[None]:
    """Turn what a corrupt, truncated or oversized model file raises into one clear ``ValueError``."""
    try:
        yield
    except (zipfile.BadZipFile, ValueError, EOFError, OSError) as error:
        raise ValueError(
            f"{name} is not a readable sb3-maddpg model (truncated or corrupt, or above a size limit: {error}). "
            "Load an earlier checkpoint (CheckpointCallback keeps them) or save the model again."
        ) from error


def read_model_members(path: PathLike) -> tuple[bytes, dict[str, bytes]]:
    """Read a saved model once, into memory and within :data:`~sb3_maddpg.common.load_limits.LIMITS`.

    :return: the file's bytes (for SB3's loader, so that it reads what was checked here, not the path
        again) and its members, decompressed
    :raises FileNotFoundError: for a path with no file
    :raises ValueError: when the file is above a limit or is not a readable zip
    """
    name = model_file_name(path)
    if not isinstance(path, io.BufferedIOBase):
        path = with_suffix(path, "zip")
        if not path.exists():
            raise FileNotFoundError(f"No saved model at {path}.")
    with _readable_model(name):
        content = read_file_bytes(path, name)
        return content, read_zip_members(content, name)


def read_archive(path: PathLike) -> tuple[io.BytesIO, dict[str, Any], dict[str, Any]]:
    """Read a saved model once (:func:`read_model_members`): its ``data`` JSON and the plain-form
    manifest, without unpickling anything.

    :return: the file's bytes, for SB3's loader, the parsed ``data`` entries, and the manifest
        (empty for a file saved before it existed)
    :raises ValueError: when the file is missing its data, is above a limit, or is not a readable model archive
    """
    content, members = read_model_members(path)
    name = model_file_name(path)
    with _readable_model(name):
        if "data" not in members or "policy.pth" not in members:
            raise ValueError("it has no 'data' or 'policy.pth' entry")
        raw = parse_json(members["data"], f"{name} (member 'data')")
        manifest = (
            parse_json(members[MANIFEST_MEMBER], f"{name} (member {MANIFEST_MEMBER!r})")
            if (MANIFEST_MEMBER in members)
            else {}
        )
        if not isinstance(raw, dict) or not isinstance(manifest, dict):
            raise ValueError("its 'data' or manifest is not a JSON object")
    return io.BytesIO(content), raw, manifest


def read_model_data(
    algorithm: type[BaseAlgorithm],
    path: PathLike,
    custom_objects: dict[str, Any] | None = None,
    allow_pickle: bool | None = None,
) -> tuple[PathLike, dict[str, Any]]:
    """A saved model's entries, each deserialised once and without running code from the file
    unless ``allow_pickle`` (or :data:`~sb3_maddpg.common.safe_serialization.ALLOW_PICKLE_ENV_VAR`).

    Handing every entry to SB3's ``load`` as ``custom_objects`` keeps SB3 from unpickling any.

    :param algorithm: the class whose ``load`` reads the file (checked against the file's algorithm)
    :param path: the file
    :param custom_objects: SB3's replacements by key (used instead of the file's entries)
    :param allow_pickle: the opt-in to unpickle entries with no plain form (``None``: the environment variable)
    :return: what to hand SB3's loader, and every entry of the file's ``data``
    """
    source, raw, manifest = read_archive(path)
    loader = f"{algorithm.__name__}.load"
    name = model_file_name(path)
    data = decode_entries(raw, manifest.get("plain", {}), custom_objects, pickle_allowed(allow_pickle), name, loader)
    check_algorithm(algorithm, manifest.get("algorithm"), data.get("policy_class"), name)
    buffer_class = data.get("replay_buffer_class")
    if buffer_class is not None and not (isinstance(buffer_class, type) and issubclass(buffer_class, ReplayBuffer)):
        raise ValueError(f"{name}: its replay_buffer_class {buffer_class!r} is not a ReplayBuffer class.")
    return source, data


def check_algorithm(algorithm: type[BaseAlgorithm], saved: str | None, policy_class: Any, source: str) -> None:
    """Refuse a file of another algorithm (an IDDPG file given to ``MADDPG.load``, or the reverse).

    :param algorithm: the loading class
    :param saved: the algorithm's name the file records (``None`` in files saved before it did)
    :param policy_class: the file's policy class
    :param source: the file, for the message
    """
    expected = getattr(algorithm, "policy_aliases", {}).get("MlpPolicy")
    ours = algorithm.__module__.startswith("sb3_maddpg.")
    problem = None
    if saved is not None and ours and saved != algorithm.__name__:
        problem = f"it holds a {saved} model"
    elif isinstance(policy_class, type) and isinstance(expected, type):
        centralised = getattr(policy_class, "centralised_critic", None)
        if not issubclass(policy_class, expected) or centralised != getattr(expected, "centralised_critic", None):
            kind = "centralised" if centralised else "local"
            problem = f"its policy class is {policy_class.__name__} ({kind} critics)"
    if problem is not None:
        raise ValueError(
            f"{source} cannot be loaded with {algorithm.__name__}.load: {problem}, and {algorithm.__name__} would "
            f"train it as another algorithm. Load it with the class that saved it (MADDPG.load or IDDPG.load)."
        )


def save_model(
    model: BaseAlgorithm,
    path: PathLike,
    exclude: list[str] | None = None,
    include: list[str] | None = None,
    extra_members: dict[str, bytes] | None = None,
) -> None:
    """SB3's ``save``, atomically, with the plain forms of SB3's pickled entries beside them.

    :param model: the model
    :param path: the destination (``.zip`` is added when it has no suffix)
    :param exclude: SB3's ``exclude``
    :param include: SB3's ``include``
    :param extra_members: more zip members (name -> bytes), e.g. a checkpoint's resume state
    """

    def write(target: PathLike) -> None:
        sb3_file = io.BytesIO()
        BaseAlgorithm.save(model, sb3_file, exclude, include)
        with zipfile.ZipFile(sb3_file) as source:
            raw = json.loads(source.read("data").decode())
            pickled = [key for key, item in raw.items() if isinstance(item, dict) and ":serialized:" in item]
            manifest = {
                "format_version": FORMAT_VERSION,
                "algorithm": type(model).__name__,
                "plain": plain_forms(vars(model), pickled),
            }
            with zipfile.ZipFile(target, "w") as out:
                for info in source.infolist():
                    out.writestr(info, source.read(info.filename))
                out.writestr(MANIFEST_MEMBER, json.dumps(manifest))
                for name, payload in (extra_members or {}).items():
                    out.writestr(name, payload)

    write_atomically(path, "zip", write)


# -- replay buffers ----------------------------------------------------------------------------------
def write_replay_buffer(buffer: ReplayBuffer, path: PathLike, num_timesteps: int | None = None) -> None:
    """Save a replay buffer as NumPy arrays (a ``.npz`` of its filled rows, see
    :mod:`~sb3_maddpg.common.buffer_files`) and plain metadata, atomically.

    SB3's path convention is kept (``.pkl`` is added when the path has none) so that SB3's and
    rl-zoo3's file names still work; the content is a ``.npz`` archive, which
    :func:`read_replay_buffer` loads with ``allow_pickle=False``.

    :param buffer: the buffer
    :param path: the destination
    :param num_timesteps: the model's step count, recorded so that a buffer is matched to its model
    """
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

    A ``.npz`` buffer is checked against its own metadata before any array is unpacked
    (:func:`~sb3_maddpg.common.buffer_files.read_buffer_file`). A pickled buffer (SB3's format, and
    sb3-maddpg's before this one) is unpickled only with the opt-in.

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


def check_agent_spec(saved: AgentSpec | None, current: AgentSpec | None) -> None:
    """Raise a clear error when a model is used with an env of other agents.

    :param saved: the spec the model was trained with
    :param current: the spec of the env it is given
    """
    if saved is None or current is None or saved == current:
        return
    if saved.n_agents != current.n_agents:
        problem = f"the model was trained with {saved.n_agents} agents, the env has {current.n_agents}"
    elif saved.discrete != current.discrete:
        problem = "the model and the env differ in discrete versus continuous actions"
    elif saved.obs_dims != current.obs_dims or saved.act_dims != current.act_dims:
        problem = "the agents' observation or action sizes differ"
    elif saved.state_dim != current.state_dim:
        problem = f"the env's global state has {current.state_dim} values, the model's had {saved.state_dim}"
    elif saved.names != current.names:
        problem = f"the agent names differ ({list(saved.names)} vs {list(current.names)})"
    else:
        return  # only the team labels differ: the networks still fit
    raise ValueError(
        f"This model does not fit the env: {problem}.\n  model: {saved.describe()}\n  env:   {current.describe()}\n"
        "Use the env the model was trained on (same scenario and agent count), or train a new model."
    )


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
            "saved with this model, resume with sb3_maddpg.common.checkpoints (sb3-maddpg train --resume), or pass "
            "check_timesteps=False to use this buffer anyway."
        )
    check_replay_buffer_fits(buffer, model, source)
    buffer.device = model.device
    model.replay_buffer = buffer
