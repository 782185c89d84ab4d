"""Bounded reads of saved files: a file is read once, into memory, within stated limits.

A model file is a zip whose members are decompressed before anything in them is parsed, so a
small file can unpack to gigabytes (a ``data`` member of 1 GB of whitespace in a 1 MB zip), and
JSON nested deep enough exhausts the parser's recursion. :func:`read_zip_members` reads every
member of a zip once, refusing a member or a total above :data:`LIMITS`; :func:`parse_json` refuses
JSON nested deeper than :attr:`LoadLimits.max_json_depth` before the parser sees it. Replay buffers
are bounded by the sizes their own metadata states (:mod:`~sb3_maddpg.common.buffer_files`) and
by :attr:`LoadLimits.max_buffer_bytes`.

The limits are generous for the files this package writes; raise them for larger models::

    from sb3_maddpg.common.load_limits import LIMITS

    LIMITS.max_member_bytes = 4 * 2**30
"""

from __future__ import annotations

import dataclasses
import io
import json
import re
import zipfile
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
            "(sb3_maddpg.common.load_limits.LIMITS.max_json_bytes: raise it if you trust the file)."
        )
    depth = json_depth(raw)
    if depth > LIMITS.max_json_depth:
        raise ValueError(
            f"{source} nests JSON {depth} deep, above the limit of {LIMITS.max_json_depth} "
            "(sb3_maddpg.common.load_limits.LIMITS.max_json_depth)."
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
            f"(sb3_maddpg.common.load_limits.LIMITS.max_{which}_bytes: raise it if you trust the file)."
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
            "(sb3_maddpg.common.load_limits.LIMITS.max_file_bytes: raise it if you trust the file)."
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
