"""SB3's ``data`` entries of a saved model, decoded safely and encoded beside SB3's pickles (see
:mod:`~sb3_maddpg.common.safe_serialization` for the plain forms and the opt-in)."""

from __future__ import annotations

import base64
from collections.abc import Iterable, Mapping
from typing import Any

import cloudpickle

from sb3_maddpg.common.safe_serialization import (
    NoPlainForm,
    PickleRequiredError,
    from_plain,
    opt_in_hint,
    to_plain,
)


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
