"""Model files: SB3's zip with the plain forms of its pickled entries beside them, read once and safely.

:func:`save` writes SB3's archive atomically, with the manifest
:data:`~sb3_maddpg.common.persistence.plain.MANIFEST_MEMBER` (the plain forms of SB3's pickled entries,
the algorithm's name, the format version). :func:`load` reads the
file once within the limits (:mod:`~sb3_maddpg.common.persistence.files`), rebuilds each entry from its
plain form (unpickling only with the opt-in), refuses a file of another algorithm or of other agents, and
hands SB3's loader the checked bytes with every entry decoded.
"""

from __future__ import annotations

import base64
import contextlib
import dataclasses
import importlib
import io
import json
import zipfile
from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import cloudpickle
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.type_aliases import GymEnv

from sb3_maddpg.common.persistence.files import (
    PathLike,
    parse_json,
    read_file_bytes,
    read_zip_members,
    with_suffix,
    write_atomically,
)
from sb3_maddpg.common.persistence.plain import (
    FORMAT_VERSION,
    MANIFEST_MEMBER,
    OWN_PACKAGE,
    NoPlainForm,
    PickleRequiredError,
    from_plain,
    opt_in_hint,
    pickle_allowed,
    register_safe_class,
    to_plain,
)
from sb3_maddpg.envs.joint_env import AgentSpec


# -- what a model class saves ----------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class SavedAttributes:
    """What a model class adds to SB3's ``save``, declared once, beside its attributes.

    ``_excluded_save_params`` returns the ``excluded`` names of the class and of its bases
    (:func:`excluded_attributes`), and :func:`register_algorithm` allows the ``value_classes`` in
    files (``register_safe_class(cls, restore_state=True)``) when the class is defined, so a saved
    value of such a class loads without unpickling. A new attribute is declared here, and only here.

    :param excluded: attributes ``save`` leaves out (rebuilt by the constructor or ``_setup_model``)
    :param value_classes: classes of saved values rebuilt from their ``__dict__`` (schedules, action noises)
    """

    excluded: tuple[str, ...] = ()
    value_classes: tuple[type, ...] = ()


#: The algorithms a checkpoint may name, by class name (each registers itself when defined).
_ALGORITHMS: dict[str, type[BaseAlgorithm]] = {}


def register_algorithm(algorithm: type[BaseAlgorithm]) -> None:
    """Record ``algorithm`` (for :func:`algorithm_named`) and allow the value classes it declares.

    Called for every subclass of :class:`~sb3_maddpg.common.off_policy_algorithm.MultiAgentOffPolicyAlgorithm`
    when it is defined (``__init_subclass__``).

    :param algorithm: the class; the ``saved_attributes`` (:class:`SavedAttributes`) of it and its bases are read
    """
    _ALGORITHMS[algorithm.__name__] = algorithm
    for value_class in _declared(algorithm, "value_classes"):
        register_safe_class(value_class, restore_state=True)


def _declared(algorithm: type[BaseAlgorithm], field: str) -> list[Any]:
    """The ``field`` of the ``saved_attributes`` that ``algorithm`` and its bases declare, bases first."""
    declarations = (vars(cls).get("saved_attributes") for cls in reversed(algorithm.__mro__))
    return [item for declared in declarations if declared is not None for item in getattr(declared, field)]


def algorithm_named(name: str | None) -> type[BaseAlgorithm] | None:
    """The registered algorithm class of this name; one of the package's own (``sb3_maddpg.MATD3``) is
    imported on first use, as ``sb3_maddpg``'s attributes are (``None``: no such class is defined)."""
    if name is not None and name not in _ALGORITHMS:
        package = importlib.import_module(OWN_PACKAGE)
        if name in getattr(package, "__all__", ()):
            getattr(package, name)  # defining the class registers it
    return _ALGORITHMS.get(name) if name is not None else None


def excluded_attributes(algorithm: type[BaseAlgorithm]) -> list[str]:
    """The attributes ``save`` leaves out: the ``excluded`` of ``algorithm``'s and its bases' ``saved_attributes``."""
    return _declared(algorithm, "excluded")


# -- reading a model file ----------------------------------------------------------------------------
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
    """Read a saved model once, into memory and within :data:`~sb3_maddpg.common.persistence.LIMITS`.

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
    unless ``allow_pickle`` (or :data:`~sb3_maddpg.common.persistence.plain.ALLOW_PICKLE_ENV_VAR`).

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


def save(
    model: BaseAlgorithm,
    path: PathLike,
    exclude: list[str] | None = None,
    include: list[str] | None = None,
    extra_members: dict[str, bytes] | None = None,
) -> None:
    """SB3's ``save``, atomically, with the plain forms of SB3's pickled entries beside them.

    :param model: the model
    :param path: the destination (``.zip`` is added when it has no suffix), or a file object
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


def load(
    algorithm: type[BaseAlgorithm],
    path: PathLike,
    env: GymEnv | None = None,
    device: th.device | str = "auto",
    custom_objects: dict[str, Any] | None = None,
    print_system_info: bool = False,
    force_reset: bool = True,
    allow_pickle: bool | None = None,
    **kwargs: Any,
) -> BaseAlgorithm:
    """SB3's ``load``, running no code from the file unless ``allow_pickle``.

    The file is read once (:func:`read_model_data`), its settings are checked by the algorithm
    (``algorithm._check_loaded_settings``) and its agents against ``env``'s, and SB3's loader is
    handed the checked bytes and every entry decoded, so that it unpickles none of them again.

    :param algorithm: the class to load (checked against the algorithm the file records)
    :param path: the file (``.zip`` is added when it has no suffix), or a file object
    :param env: SB3's: the env to train or act on (``None``: predict only)
    :param device: SB3's: the torch device
    :param custom_objects: SB3's: replacements for the file's entries, by key
    :param print_system_info: SB3's: print the saved and current system info
    :param force_reset: SB3's: reset the env before training
    :param allow_pickle: unpickle entries without a plain form; ``None``: the environment variable
        :data:`~sb3_maddpg.common.persistence.plain.ALLOW_PICKLE_ENV_VAR`
    :param kwargs: SB3's: attributes to set on the loaded model
    :return: the loaded model
    """
    source, data = read_model_data(algorithm, path, custom_objects, allow_pickle)
    # custom_objects replace the file's entries as the caller says (rl-zoo3's enjoy: learning_rate=0.0).
    from_file = {key: value for key, value in data.items() if key not in (custom_objects or {})}
    algorithm._check_loaded_settings(from_file, kwargs, model_file_name(path))
    if env is not None:
        check_agent_spec(data.get("agent_spec"), algorithm._agent_spec_of(algorithm._wrap_env(env, 0)))
    return BaseAlgorithm.load.__func__(  # SB3's own load, on ``algorithm`` (as super().load in a classmethod)
        algorithm,
        source,
        env=env,
        device=device,
        custom_objects=data,  # every entry: SB3 unpickles none of them again
        print_system_info=print_system_info,
        force_reset=force_reset,
        **kwargs,
    )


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


# -- the data entries ------------------------------------------------------------------------------
def plain_forms(data: Mapping[str, Any], keys: Iterable[str]) -> dict[str, Any]:
    """The plain forms of the entries ``keys`` of ``data`` that have one (SB3 pickles these)."""
    forms = {}
    for key in keys:
        try:
            forms[key] = to_plain(data[key])
        except NoPlainForm:
            continue
    return forms


def decode_entries(
    raw: Mapping[str, Any],
    plain: Mapping[str, Any],
    custom_objects: Mapping[str, Any] | None,
    allow_pickle: bool,
    source: str,
    loader: str,
) -> dict[str, Any]:
    """SB3's ``json_to_data``, safely: each entry from ``custom_objects``, its plain form, its JSON
    value or (opted in only) its pickle, unpickled once.

    :param raw: the parsed ``data`` JSON
    :param plain: the plain forms from :data:`MANIFEST_MEMBER` (empty for files saved before it existed)
    :param custom_objects: SB3's replacements by key
    :param allow_pickle: whether pickled entries without a plain form may be unpickled
    :param source: the file, for messages
    :param loader: the loading call, for messages (``"MADDPG.load"``)
    :raises PickleRequiredError: when an entry needs unpickling without the opt-in
    """
    custom_objects = custom_objects or {}
    data: dict[str, Any] = {}
    needs_pickle = []
    for key, item in raw.items():
        if key in custom_objects:
            data[key] = custom_objects[key]
        elif not (isinstance(item, dict) and ":serialized:" in item):
            data[key] = item
        elif key in plain:
            data[key] = from_plain(plain[key])
        elif allow_pickle:
            try:
                data[key] = cloudpickle.loads(base64.b64decode(item[":serialized:"].encode()))
            except Exception as error:
                raise ValueError(
                    f"{source}: the entry {key!r} cannot be unpickled ({type(error).__name__}: {error}); "
                    f"replace it with {loader}(..., custom_objects={{{key!r}: ...}})."
                ) from error
        else:
            needs_pickle.append(repr(key))
    if needs_pickle:
        raise PickleRequiredError(
            f"{source} holds entries that only unpickling can rebuild: {', '.join(needs_pickle)}. "
            f"{opt_in_hint(loader)} Or replace them with custom_objects={{name: value}}."
        )
    return data
