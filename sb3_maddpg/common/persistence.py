"""Safe saving and clear loading errors for multi-agent models."""

from __future__ import annotations

import io
import json
import os
import pathlib
import zipfile
from collections.abc import Callable
from typing import Any

from stable_baselines3.common.save_util import json_to_data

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
    temporary = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    try:
        write(temporary)
        os.replace(temporary, final)
    finally:
        temporary.unlink(missing_ok=True)


def read_saved_data(path: PathLike, custom_objects: dict[str, Any] | None = None) -> dict[str, Any]:
    """Read a saved model's ``data`` (hyperparameters, spaces, agent spec) without its weights.

    :raises ValueError: when the file is missing its data or is not a readable model archive
    """
    if isinstance(path, io.BufferedIOBase):
        return {}
    archive = with_suffix(path, "zip")
    if not archive.exists():
        raise FileNotFoundError(f"No saved model at {archive}.")
    try:
        with zipfile.ZipFile(archive) as zf:
            if "data" not in zf.namelist() or "policy.pth" not in zf.namelist():
                raise ValueError("it has no 'data' or 'policy.pth' entry")
            text = zf.read("data").decode()
            bad_member = zf.testzip()
            if bad_member is not None:
                raise ValueError(f"the entry {bad_member!r} fails its checksum")
        return json_to_data(text, custom_objects=custom_objects)
    except (zipfile.BadZipFile, ValueError, json.JSONDecodeError, EOFError, OSError) as error:
        raise ValueError(
            f"{archive} is not a readable sb3-maddpg model (truncated or corrupt: {error}). "
            "Load an earlier checkpoint (CheckpointCallback keeps them) or save the model again."
        ) from error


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
