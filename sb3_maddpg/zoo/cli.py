"""``sb3-maddpg``: rl-zoo3's commands with MADDPG, IDDPG and the sb3-maddpg environments.

::

    sb3-maddpg train --algo maddpg --env sb3_maddpg/SimpleSpread-v0 [rl-zoo3 train options]
    sb3-maddpg enjoy --algo maddpg --env sb3_maddpg/SimpleSpread-v0
    sb3-maddpg record_video --algo maddpg --env sb3_maddpg/SimpleSpread-v0 -n 100
    sb3-maddpg plot_train -a maddpg -e sb3_maddpg/SimpleSpread-v0 -f logs --save-figure curve.png
    sb3-maddpg all_plots -a maddpg -e sb3_maddpg/SimpleSpread-v0 -f logs -o results --save-figure evals.png
    sb3-maddpg plot_from_file -i results.pkl -o results.png --format png

Each command registers the algorithms with rl-zoo3 (:mod:`sb3_maddpg.zoo.registration`), adjusts
the arguments as listed below, and runs rl-zoo3's own function unchanged; every rl-zoo3 option
works. The adjustments, all overridable by passing the option yourself:

- ``train``, ``enjoy``, ``record_video``: ``--algo maddpg`` when no ``--algo`` is given;
- ``train``: ``--resume [CHECKPOINT]`` continues a killed run from its latest resumable checkpoint
  (the newest under ``-f``'s ``<algo>/<env>_*`` folders, or the one given) to the same total
  budget ``-n``, with its replay buffer and RNG states (:mod:`sb3_maddpg.common.persistence.checkpoints`;
  ``--save-freq N`` writes such checkpoints); ``-i model.zip`` loads only the replay buffer saved
  with that model and counts steps on from it;
- ``train``, ``enjoy``, ``record_video``: ``--allow-pickle`` lets models and replay buffers
  whose entries have no plain form (a custom callable, or files saved before sb3-maddpg wrote
  plain forms) be unpickled, which runs code from the file: only for files you trust (the same
  as ``SB3_MADDPG_ALLOW_PICKLE=1``; see :mod:`sb3_maddpg.common.persistence.plain`);
- ``train``, ``enjoy``, ``record_video``: a run's ``VecNormalize`` statistics are read from the
  ``vecnormalize.json`` that ``train`` writes beside rl-zoo3's ``vecnormalize.pkl``; a pickle
  with no such file is read only with ``--allow-pickle`` (:mod:`sb3_maddpg.common.persistence.normalization`);
- ``train``: ``--conf-file`` = the packaged ``hyperparams/<algo>.yml`` and ``--gym-packages
  sb3_maddpg``; the extra option ``--preset NAME`` merges the YAML's ``NAME`` entry (``paper``:
  the MADDPG paper's settings) into ``-params`` (your own ``-params`` win); with a database
  ``--storage``, Optuna's tables are created first, safely when several workers start at once
  (:func:`init_rdb_storage`);
- ``enjoy``, ``record_video``: ``-f logs`` (where ``train`` writes; rl-zoo3 defaults to its
  ``rl-trained-agents`` download folder), and the model is loaded without a training-size
  replay buffer;
- ``enjoy``: ``--gym-packages``; it shows the agents in a window (``render_mode="human"``, as
  rl-zoo3 asks for) unless ``--no-render`` is given (on a machine without a display: there the
  window would be invisible, and a warning says so);
- ``plot_train``, ``all_plots``: env ids in ``-e`` become the dashed folder names
  (``sb3_maddpg/SimpleSpread-v0`` -> ``sb3_maddpg-SimpleSpread-v0``), without which the plots
  silently find nothing;
- plots: the extra option ``--save-figure PATH`` writes every figure (PNG, PDF, ... by the
  suffix; ``PATH_<i>.png`` when there are several) instead of showing them.

torch runs on one thread (fastest for these small networks, and much faster than several
threads on a loaded 2-core machine); set ``SB3_MADDPG_NUM_THREADS`` (or pass ``--num-threads``
to ``train``/``enjoy``) to change it.
"""

from __future__ import annotations

import functools
import importlib.util
import os
import pathlib
import runpy
import sys
import time
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from unittest import mock

import yaml

from sb3_maddpg.zoo.argv import has_option, matches, option_value

COMMANDS = ("train", "enjoy", "record_video", "plot_train", "plot_from_file", "all_plots")
THREADS_ENV_VAR = "SB3_MADDPG_NUM_THREADS"
DEFAULT_ALGO = "maddpg"
DEFAULT_LOG_FOLDER = "logs"
#: What each command imports from the ``zoo`` extra (rl-zoo3 itself imports optuna in every command).
ZOO_EXTRA_MODULES = {"record_video": ("moviepy",), "all_plots": ("pandas", "seaborn", "scipy")}

USAGE = f"""usage: sb3-maddpg {{{",".join(COMMANDS)}}} [options]

rl-zoo3's commands with MADDPG and IDDPG registered and the sb3-maddpg hyperparameters found.
`sb3-maddpg <command> --help` lists the options of each (they are rl-zoo3's).
Extra options: train --preset NAME, --resume [CHECKPOINT]; train, enjoy, record_video --allow-pickle;
plot_train, all_plots, plot_from_file --save-figure PATH.
"""


# -- argv helpers ---------------------------------------------------------------------------------------
def _pop_option(argv: list[str], flag: str) -> str | None:
    """Remove one of our own options (rl-zoo3 does not know it) from ``argv`` and return its value."""
    for i, token in enumerate(argv):
        if token == flag:
            if i + 1 >= len(argv):
                raise SystemExit(f"sb3-maddpg: {flag} needs a value.")
            value = argv[i + 1]
            del argv[i : i + 2]
            return value
        if token.startswith(f"{flag}="):
            del argv[i]
            return token.split("=", 1)[1]
    return None


def _pop_flag(argv: list[str], flag: str) -> bool:
    """Remove a value-less option of our own from ``argv``; whether it was there."""
    present = flag in argv
    argv[:] = [token for token in argv if token != flag]
    return present


def _pop_optional_value(argv: list[str], flag: str) -> tuple[bool, str | None]:
    """Remove an option whose value may be left out (``--resume`` or ``--resume PATH``)."""
    for i, token in enumerate(argv):
        if token.startswith(f"{flag}="):
            del argv[i]
            return True, token.split("=", 1)[1]
        if token == flag:
            value = argv[i + 1] if i + 1 < len(argv) and not argv[i + 1].startswith("-") else None
            del argv[i : i + (2 if value is not None else 1)]
            return True, value
    return False, None


def _map_option_values(argv: list[str], flags: Sequence[str], transform: Callable[[str], str]) -> list[str]:
    """Apply ``transform`` to every value of a many-value option (until the next option)."""
    out, in_values = [], False
    for token in argv:
        if token.startswith("-") and not _is_number(token):
            in_values = token in flags
            if matches(token, flags) and "=" in token:
                name, value = token.split("=", 1)
                token = f"{name}={transform(value)}"
        elif in_values:
            token = transform(token)
        out.append(token)
    return out


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def dashed_env_name(env_id: str) -> str:
    """rl-zoo3's folder name of an env id (``sb3_maddpg/X-v0`` -> ``sb3_maddpg-X-v0``)."""
    return env_id.replace("/", "-")


# -- presets --------------------------------------------------------------------------------------------
def preset_params(algo: str, preset: str) -> list[str]:
    """The ``-params`` tokens (``key:python-literal``) of the YAML entry ``preset`` of ``algo``.

    :param algo: ``"maddpg"`` or ``"iddpg"``
    :param preset: a top-level key of the packaged YAML file, e.g. ``"paper"``
    """
    from sb3_maddpg.zoo.registration import hyperparams_file

    entries = yaml.safe_load(hyperparams_file(algo).read_text())
    if preset not in entries:
        presets = sorted(key for key in entries if "/" not in key)
        raise SystemExit(f"sb3-maddpg: no preset {preset!r} for {algo}: choose one of {presets}.")
    # rl-zoo3 evaluates each value (in rl_zoo3.utils), so pass Python literals: strings stay strings
    # (policy_kwargs is evaluated a second time by the experiment manager, like a YAML string).
    return [f"{key}:{value!r}" for key, value in entries[preset].items()]


def _merge_params(argv: list[str], tokens: list[str]) -> list[str]:
    """Put ``tokens`` first in the last ``-params`` list (rl-zoo3 keeps the last value of a key), or add one."""
    flags = ("-params", "--hyperparams")
    positions = [i for i, token in enumerate(argv) if token in flags]
    if not positions:
        return [*argv, "-params", *tokens]
    at = positions[-1] + 1
    return [*argv[:at], *tokens, *argv[at:]]


# -- Optuna storage -------------------------------------------------------------------------------------
def init_rdb_storage(url: str, attempts: int = 5) -> None:
    """Create Optuna's tables in the database ``url`` unless they exist, tolerating other workers doing it too.

    Workers started together on a fresh database race to create the schema, and the losers fail
    with a unique-key violation inside SQLAlchemy; trying again after the winner is done succeeds.

    :param url: an SQLAlchemy database URL, e.g. ``postgresql+psycopg2://user@host:5432/db``
    :param attempts: tries before the error is raised
    """
    import optuna
    import sqlalchemy.exc

    for attempt in range(attempts):
        try:
            optuna.storages.RDBStorage(url)
            return
        except ImportError as error:
            hint = ""
            if url.startswith("postgresql://"):
                hint = (
                    " SQLAlchemy 2.1 maps postgresql:// to psycopg 3: write postgresql+psycopg2:// to use "
                    "psycopg2 (installed by the zoo extra)."
                )
            raise SystemExit(f"sb3-maddpg: no database driver for {url!r}: {error}{hint}") from error
        except (sqlalchemy.exc.IntegrityError, sqlalchemy.exc.ProgrammingError):
            if attempt == attempts - 1:
                raise
            time.sleep(0.5 * (attempt + 1))


# -- commands -------------------------------------------------------------------------------------------
def _algo_of(argv: Sequence[str]) -> str:
    return option_value(argv, "--algo") or DEFAULT_ALGO


def find_resume_checkpoint(argv: list[str], given: str | None) -> pathlib.Path:
    """The checkpoint ``--resume`` continues (:func:`sb3_maddpg.zoo.cli_checks.choose_resume_checkpoint`)."""
    from sb3_maddpg.zoo.cli_checks import choose_resume_checkpoint

    folder = option_value(argv, "-f", "--log-folder") or DEFAULT_LOG_FOLDER
    return choose_resume_checkpoint(argv, given, _algo_of(argv), folder, option_value(argv, "--env"))


def _prepare_resume(argv: list[str]) -> pathlib.Path | None:
    """Take ``--resume [PATH]`` out of ``argv``; name its checkpoint with ``-i`` for rl-zoo3's
    continue-training path, and return it (``None`` without ``--resume``)."""
    resuming, given = _pop_optional_value(argv, "--resume")
    if not resuming:
        return None
    if has_option(argv, "-i", "--trained-agent"):
        raise SystemExit("sb3-maddpg: give either --resume or -i, not both.")
    checkpoint = find_resume_checkpoint(argv, given)
    argv += ["-i", str(checkpoint)]
    return checkpoint


def _prepare_train(argv: list[str]) -> list[str]:
    from sb3_maddpg.zoo.registration import ZOO_ALGOS, hyperparams_file

    preset = _pop_option(argv, "--preset")
    algo = _algo_of(argv)
    storage = option_value(argv, "--storage")
    if storage and not storage.endswith(".log"):
        init_rdb_storage(storage)
    # Injected options go first: where a user passes the same option, argparse keeps the user's (the last).
    front = [] if has_option(argv, "--algo") else ["--algo", DEFAULT_ALGO]
    if algo in ZOO_ALGOS:
        front += ["--conf-file", str(hyperparams_file(algo))]
    if not has_option(argv, "--gym-packages"):
        front += ["--gym-packages", "sb3_maddpg"]
    argv = [*front, *argv]
    if preset:
        if algo not in ZOO_ALGOS:
            raise SystemExit(f"sb3-maddpg: --preset needs --algo {', '.join(ZOO_ALGOS)}, not {algo!r}.")
        argv = _merge_params(argv, preset_params(algo, preset))
    return argv


def _prepare_playback(argv: list[str], command: str) -> list[str]:
    front = [] if has_option(argv, "--algo") else ["--algo", DEFAULT_ALGO]
    front += ["-f", DEFAULT_LOG_FOLDER]
    if command == "enjoy" and not has_option(argv, "--gym-packages"):
        front += ["--gym-packages", "sb3_maddpg"]
    return [*front, *argv]


def _run_plot(function: Callable[[], None], save_figure: str | None) -> None:
    if save_figure is None:
        function()
        return
    import matplotlib.pyplot as plt

    plt.switch_backend("Agg")  # no window: the figures are written instead
    plt.close("all")
    function()
    figures = [plt.figure(number) for number in plt.get_fignums()]
    if not figures:
        raise SystemExit("sb3-maddpg: the plot command drew no figure.")
    path = pathlib.Path(save_figure)
    path.parent.mkdir(parents=True, exist_ok=True)
    for i, figure in enumerate(figures):
        target = path if len(figures) == 1 else path.with_name(f"{path.stem}_{i}{path.suffix}")
        figure.savefig(target, bbox_inches="tight")
        print(f"Saved {target}")
    plt.close("all")


def _set_threads() -> None:
    import torch as th

    value = os.environ.get(THREADS_ENV_VAR, "1")
    try:
        threads = int(value)
    except ValueError:
        raise SystemExit(f"sb3-maddpg: {THREADS_ENV_VAR} must be a whole number of threads, got {value!r}.") from None
    if threads > 0:  # 0 or less: torch's default
        th.set_num_threads(threads)


def require_zoo_extra(command: str) -> None:
    """Stop with the install command when a module of the ``zoo`` extra that ``command`` needs is missing."""
    needed = ("rl_zoo3", "optuna", *ZOO_EXTRA_MODULES.get(command, ()))
    missing = [name for name in needed if importlib.util.find_spec(name) is None]
    if missing:
        raise SystemExit(
            f"sb3-maddpg {command} needs the zoo extra ({', '.join(missing)} not installed): "
            'pip install -e ".[zoo]" from a clone of sb3-maddpg (or pip install rl_zoo3 optuna tensorboard).'
        )


def main(argv: Sequence[str] | None = None) -> None:
    """Run ``sb3-maddpg <command> [options]`` (``argv`` defaults to ``sys.argv[1:]``)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help"):
        print(USAGE)
        return
    command, args = args[0], args[1:]
    if command not in COMMANDS:
        raise SystemExit(f"sb3-maddpg: unknown command {command!r}; choose one of {', '.join(COMMANDS)}.")
    require_zoo_extra(command)
    from sb3_maddpg.zoo.cli_checks import check_command_line

    check_command_line(command, args)

    import sb3_maddpg  # noqa: F401  (registers the env ids, here and in forkserver workers)
    from sb3_maddpg.zoo.gym_packages import import_gym_packages
    from sb3_maddpg.zoo.registration import register

    _set_threads()
    register(playback=command in ("enjoy", "record_video"))

    save_figure = checkpoint = None
    allow_pickle = command in ("train", "enjoy", "record_video") and _pop_flag(args, "--allow-pickle")
    args = import_gym_packages(command, args)  # record_video and the plots: rl-zoo3 lacks the option there
    if command == "train":
        checkpoint = _prepare_resume(args)
        args = _prepare_train(args)
    elif command in ("enjoy", "record_video"):
        args = _prepare_playback(args, command)
    else:
        save_figure = _pop_option(args, "--save-figure")
        if command in ("plot_train", "all_plots"):
            args = _map_option_values(args, ("-e", "--env"), dashed_env_name)

    from sb3_maddpg.common.persistence.normalization import plain_vec_normalize_loads
    from sb3_maddpg.common.persistence.plain import ALLOW_PICKLE_ENV_VAR

    # rl-zoo3 calls load() itself: the opt-in goes through the environment.
    opt_in = mock.patch.dict(os.environ, {ALLOW_PICKLE_ENV_VAR: "1"}) if allow_pickle else nullcontext()
    loads = plain_vec_normalize_loads() if command in ("train", "enjoy", "record_video") else nullcontext()
    saved_argv, sys.argv = sys.argv, [f"sb3-maddpg {command}", *args]
    try:
        with opt_in, loads:
            if command == "train":
                _train(checkpoint)
            elif command == "enjoy":
                from rl_zoo3.enjoy import enjoy

                enjoy()
            elif command == "record_video":
                # rl_zoo3.record_video has no function: it runs as a script.
                runpy.run_module("rl_zoo3.record_video", run_name="__main__", alter_sys=False)
            else:
                from rl_zoo3 import plots

                _run_plot(getattr(plots, command), save_figure)  # type: ignore[arg-type]
    finally:
        sys.argv = saved_argv


def _train(checkpoint: pathlib.Path | None) -> None:
    """rl-zoo3's ``train`` with :class:`sb3_maddpg.zoo.experiment.ExperimentManager` in place of its own."""
    import rl_zoo3.train

    from sb3_maddpg.zoo.experiment import ExperimentManager

    original = rl_zoo3.train.ExperimentManager
    rl_zoo3.train.ExperimentManager = functools.partial(ExperimentManager, resume_from=checkpoint)
    try:
        rl_zoo3.train.train()
    finally:
        rl_zoo3.train.ExperimentManager = original
