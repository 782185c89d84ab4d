"""Reading and writing saved files safely: bounded reads, and atomic writes.

A write goes through a temporary file renamed into place (:func:`write_atomically`), so a crash never
leaves a truncated file where a good one was; a read takes a file once, into memory, within stated limits.

A model file is a zip whose members are decompressed before anything in them is parsed, so a
small file can unpack to gigabytes (a ``data`` member of 1 GB of whitespace in a 1 MB zip), and
JSON nested deep enough exhausts the parser's recursion. :func:`read_zip_members` reads every
member of a zip once, refusing a member or a total above :data:`LIMITS`; :func:`parse_json` refuses
JSON nested deeper than :attr:`LoadLimits.max_json_depth` before the parser sees it. Replay buffers
are bounded by the sizes their own metadata states (:mod:`~sb3_maddpg.common.persistence.replay_buffers`) and
by :attr:`LoadLimits.max_buffer_bytes`.

The limits are generous for the files this package writes; raise them for larger models::

    from sb3_maddpg.common.persistence import LIMITS

    LIMITS.max_member_bytes = 4 * 2**30
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
import pathlib
import re
import zipfile
from collections.abc import Callable
from typing import Any

import numpy as np

MiB = 2**20
GiB = 2**30


@dataclasses.dataclass
class LoadLimits:
    """What a loaded file may hold (bytes after decompression).

    :param max_file_bytes: a model file on disk
    :param max_member_bytes: one member of a model zip (``policy.pth``, the optimizers' states)
    :param max_total_bytes: all members of a model zip together
    :param max_json_bytes: one JSON member or file (a model's ``data`` and plain forms, a replay
        buffer's metadata, ``vecnormalize.json``)
    :param max_json_depth: nesting of JSON arrays and objects (this package writes at most about 12)
    :param max_buffer_bytes: all arrays of a replay buffer file together
    """

    max_file_bytes: int = 2 * GiB
    max_member_bytes: int = 1 * GiB
    max_total_bytes: int = 2 * GiB
    max_json_bytes: int = 64 * MiB
    max_json_depth: int = 100
    max_buffer_bytes: int = 64 * GiB


#: The limits in force (change their fields to adjust them).
LIMITS = LoadLimits()

#: A JSON string (the unrolled form: runs of plain characters between escapes, fast on long strings).
_JSON_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"', re.DOTALL)


def json_depth(raw: bytes) -> int:
    """The deepest nesting of arrays and objects in the JSON text ``raw`` (strings skipped)."""
    skeleton = np.frombuffer(_JSON_STRING.sub(b'""', raw), dtype=np.uint8)
    opens = (skeleton == ord("[")) | (skeleton == ord("{"))
    closes = (skeleton == ord("]")) | (skeleton == ord("}"))
    return int(np.cumsum(opens.astype(np.int64) - closes, dtype=np.int64).max(initial=0))


def parse_json(raw: bytes | str, source: str) -> Any:
    """``json.loads`` within :data:`LIMITS` (size and depth).

    :param raw: the JSON text
    :param source: what the message calls it (a file and member)
    :raises ValueError: above a limit, or for text that is not JSON
    """
    raw = raw.encode() if isinstance(raw, str) else raw
    if len(raw) > LIMITS.max_json_bytes:
        raise ValueError(
            f"{source} holds {len(raw):,} bytes of JSON, above the limit of {LIMITS.max_json_bytes:,} "
            "(sb3_maddpg.common.persistence.LIMITS.max_json_bytes: raise it if you trust the file)."
        )
    depth = json_depth(raw)
    if depth > LIMITS.max_json_depth:
        raise ValueError(
            f"{source} nests JSON {depth} deep, above the limit of {LIMITS.max_json_depth} "
            "(sb3_maddpg.common.persistence.LIMITS.max_json_depth)."
        )
    try:
        return json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ValueError(f"{source} is not valid JSON ({error}).") from None


def _read_member(zf: zipfile.ZipFile, info: zipfile.ZipInfo, room: int, source: str) -> bytes:
    limit = min(LIMITS.max_member_bytes, room)
    with zf.open(info) as member:  # the declared size may lie: read one byte past the limit at most
        content = member.read(limit + 1)
    if len(content) > limit:
        which = "member" if LIMITS.max_member_bytes <= room else "total"
        raise ValueError(
            f"{source}: the member {info.filename!r} unpacks to more than {limit:,} bytes, above the {which} limit "
            f"(sb3_maddpg.common.persistence.LIMITS.max_{which}_bytes: raise it if you trust the file)."
        )
    return content


def read_file_bytes(path: Any, source: str) -> bytes:
    """The bytes of a file (a path or a binary file object), once, within :attr:`LoadLimits.max_file_bytes`."""
    if isinstance(path, io.IOBase):
        content = path.read(LIMITS.max_file_bytes + 1)
    else:
        with open(path, "rb") as file:
            content = file.read(LIMITS.max_file_bytes + 1)
    if len(content) > LIMITS.max_file_bytes:
        raise ValueError(
            f"{source} is larger than {LIMITS.max_file_bytes:,} bytes "
            "(sb3_maddpg.common.persistence.LIMITS.max_file_bytes: raise it if you trust the file)."
        )
    return content


def read_zip_members(content: bytes, source: str) -> dict[str, bytes]:
    """Every member of the zip ``content``, decompressed and checksummed, within :data:`LIMITS`.

    :raises ValueError: above a limit; ``zipfile.BadZipFile`` for a corrupt zip or a checksum that fails
    """
    members: dict[str, bytes] = {}
    with zipfile.ZipFile(io.BytesIO(content)) as zf:
        room = LIMITS.max_total_bytes
        for info in zf.infolist():
            if info.filename in members:
                raise ValueError(f"{source} holds the member {info.filename!r} twice.")
            members[info.filename] = _read_member(zf, info, room, source)
            room -= len(members[info.filename])
    return members


# -- atomic writes -------------------------------------------------------------------------------------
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
