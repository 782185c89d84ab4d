"""Reading rl-zoo3 command lines as argparse would: ``--flag value`` and ``--flag=value``."""

from __future__ import annotations

from collections.abc import Sequence


def matches(token: str, flags: Sequence[str]) -> bool:
    """Whether ``token`` is one of ``flags``, or a long flag of them with its value (``--env=ID``)."""
    return token in flags or any(token.startswith(f"{flag}=") for flag in flags if flag.startswith("--"))


def has_option(argv: Sequence[str], *flags: str) -> bool:
    return any(matches(token, flags) for token in argv)


def option_value(argv: Sequence[str], *flags: str) -> str | None:
    """The value of the last occurrence of a one-value option, ``None`` when absent."""
    value = None
    for i, token in enumerate(argv):
        if token in flags and i + 1 < len(argv):
            value = argv[i + 1]
        elif matches(token, flags) and "=" in token:
            value = token.split("=", 1)[1]
    return value
