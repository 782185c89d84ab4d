"""Sphinx extension: the parameters of a class as its user calls it, each with its description.

A subclass that changes a few defaults (``IDDPG``, ``MATD3``, IDDPG's policy) describes only what it
changes, as SB3's ``DDPG`` does beside ``TD3``; its ``__init__`` is inherited, or written out with its
own defaults. For its page this extension

- leaves out private parameters (``_init_setup_model``, which only ``load`` passes);
- describes every parameter, taking the description from the nearest class of the MRO whose
  docstring has one, so each description is written once, where the parameter is defined.
"""

from __future__ import annotations

import inspect
import re
from typing import Any

from sphinx.application import Sphinx

#: The classes whose signatures and parameter lists are completed (this package's own).
PACKAGE = "sb3_maddpg"
PARAM_FIELD = re.compile(r"^:param (?:[^:]*\s)?(\w+):")


def public_parameters(cls: type) -> list[inspect.Parameter]:
    """The parameters of ``cls(...)``, less the private ones."""
    signature = inspect.signature(cls.__init__).parameters.values()
    return [
        p.replace(annotation=inspect.Parameter.empty, default=readable_default(p.default))
        for p in signature
        if p.name != "self" and not p.name.startswith("_")
    ]


class _Written(str):
    """A default written as source (``nn.ReLU``) rather than as its ``repr`` (``<class '...'>``)."""

    def __repr__(self) -> str:
        return str(self)


def readable_default(default: Any) -> Any:
    if default is inspect.Parameter.empty or not isinstance(default, type):
        return default
    module = "nn" if default.__module__.startswith("torch.nn") else default.__module__
    return _Written(f"{module}.{default.__qualname__}")


def parameter_descriptions(docstring_lines: list[str]) -> tuple[list[str], dict[str, list[str]]]:
    """The lines that are not ``:param:`` fields, and each field's lines by parameter name."""
    other, fields, current = [], {}, None
    for line in docstring_lines:
        match = PARAM_FIELD.match(line)
        if match:
            current = fields.setdefault(match.group(1), [])
            current.append(line)
        elif current is not None and line.startswith((" ", "\t")):
            current.append(line)
        else:
            current = None
            other.append(line)
    return other, fields


def described_parameters(cls: type) -> dict[str, list[str]]:
    """Each parameter's ``:param:`` field, from the nearest class of the MRO that describes it."""
    fields: dict[str, list[str]] = {}
    for klass in reversed(cls.__mro__):
        fields.update(parameter_descriptions((inspect.getdoc(klass) or "").splitlines())[1])
    return fields


def is_completed(what: str, obj: Any) -> bool:
    return what == "class" and isinstance(obj, type) and obj.__module__.startswith(PACKAGE)


def complete_signature(app, what, name, obj, options, signature, return_annotation):
    if not is_completed(what, obj) or signature is None:
        return None
    try:
        return str(inspect.Signature(public_parameters(obj))), return_annotation
    except ValueError:  # an order Python would refuse: leave autodoc's signature
        return None


def complete_docstring(app, what, name, obj, options, lines: list[str]) -> None:
    if not is_completed(what, obj):
        return
    other, _ = parameter_descriptions(lines)
    while other and not other[-1].strip():
        other.pop()
    fields = described_parameters(obj)
    listed = [line for p in public_parameters(obj) for line in fields.get(p.name, [])]
    lines[:] = other + ([""] if other and listed else []) + listed


def setup(app: Sphinx) -> dict[str, Any]:
    app.connect("autodoc-process-signature", complete_signature)
    app.connect("autodoc-process-docstring", complete_docstring)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
