"""``--gym-packages`` for every command: the modules that register a user's env ids.

rl-zoo3's ``train`` and ``enjoy`` take ``--gym-packages``; its ``record_video`` and plot scripts do not,
and fail on an id only such a module registers (``KeyError``). For those commands the option is taken
out of the command line here, and its modules are imported before the command runs.
"""

from __future__ import annotations

import importlib

#: The commands whose rl-zoo3 parser knows ``--gym-packages`` itself.
ZOO_PARSES_GYM_PACKAGES = ("train", "enjoy")


def import_gym_packages(command: str, argv: list[str]) -> list[str]:
    """Import the modules of ``--gym-packages M1 M2 ...`` and drop the option, for commands rl-zoo3 lacks it in.

    :param command: the ``sb3-maddpg`` command
    :param argv: its arguments
    :return: the arguments rl-zoo3 gets
    :raises SystemExit: for a module that cannot be imported, naming it
    """
    if command in ZOO_PARSES_GYM_PACKAGES or "--gym-packages" not in argv:
        return argv
    start = argv.index("--gym-packages")
    end = start + 1
    while end < len(argv) and not argv[end].startswith("-"):
        end += 1
    modules = argv[start + 1 : end]
    if not modules:
        raise SystemExit("sb3-maddpg: --gym-packages needs at least one module name.")
    for module in modules:
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise SystemExit(f"sb3-maddpg: --gym-packages {module}: cannot import it ({error}).") from None
    return argv[:start] + argv[end:]
