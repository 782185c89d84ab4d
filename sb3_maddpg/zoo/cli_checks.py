"""What ``sb3-maddpg`` checks in a command line before rl-zoo3 sees it, and how ``--resume`` picks its run.

rl-zoo3 ``eval``s each ``-params`` value and reports a malformed one as a raw ``SyntaxError``,
runs the YAML's whole budget for ``-n -5``, and fails at the end of ``record_video`` when the
output folder is not writable. These are refused here, at once, with the fix in the message.
"""

from __future__ import annotations

import os
import pathlib
from collections.abc import Sequence

from sb3_maddpg.zoo.argv import has_option, option_value

#: rl-zoo3's options that take ``key:value`` tokens.
PARAMS_FLAGS = ("-params", "--hyperparams", "--env-kwargs", "--eval-env-kwargs")
#: rl-zoo3's options that take a count of env steps.
STEP_FLAGS = ("-n", "--n-timesteps")


def _values_after(argv: Sequence[str], flags: Sequence[str]) -> list[tuple[str, str]]:
    """``(flag, token)`` for each token that follows one of ``flags``, up to the next option."""
    found, current = [], None
    for token in argv:
        if token.startswith("-") and not token.lstrip("-").replace(".", "", 1).isdigit():
            current = token if token in flags else None
        elif current is not None:
            found.append((current, token))
    return found


def check_params(argv: Sequence[str]) -> None:
    """Every ``-params`` (and ``--env-kwargs``) token is ``key:python-expression``.

    :raises SystemExit: naming the token and the form it needs
    """
    for flag, token in _values_after(argv, PARAMS_FLAGS):
        key, colon, value = token.partition(":")
        problem = None
        if not colon or not key.isidentifier() or not value.strip():
            problem = "it is not key:value"
        else:
            try:
                compile(value, "<-params>", "eval")  # compiled only: rl-zoo3 evaluates it
            except SyntaxError as error:
                problem = f"its value is not a Python expression ({error.msg})"
        if problem:
            raise SystemExit(
                f"sb3-maddpg: {flag} {token!r}: {problem}. Write key:value tokens, e.g. {flag} batch_size:256 "
                'gamma:0.95 "policy_kwargs:dict(net_arch=[64, 64])".'
            )


def check_steps(argv: Sequence[str]) -> None:
    """``-n`` is a whole number of env steps > 0 (rl-zoo3 takes ``-n -5`` as "the YAML's budget")."""
    if not has_option(argv, *STEP_FLAGS):
        return
    value = option_value(argv, *STEP_FLAGS) or ""
    if not (value.isdigit() and int(value) > 0):
        raise SystemExit(
            f"sb3-maddpg: -n {value!r}: the number of env steps is a whole number > 0 (leave -n out "
            "for the YAML entry's n_timesteps)."
        )


def check_output_folder(argv: Sequence[str]) -> None:
    """``record_video -o FOLDER``: the folder (or its nearest existing parent) is writable."""
    value = option_value(argv, "-o", "--output-folder")
    if value is None:
        return
    folder = pathlib.Path(value)
    existing = next((path for path in (folder, *folder.parents) if path.exists()), pathlib.Path("."))
    if not (existing.is_dir() and os.access(existing, os.W_OK | os.X_OK)):
        raise SystemExit(
            f"sb3-maddpg: -o {folder}: {existing} is not a folder this user can write to; choose another output folder."
        )


def check_command_line(command: str, argv: Sequence[str]) -> None:
    """The checks above for ``command``'s options.

    :raises SystemExit: for the first bad option
    """
    if command in ("train", "enjoy", "record_video"):
        check_params(argv)
        check_steps(argv)
    if command == "record_video":
        check_output_folder(argv)


def choose_resume_checkpoint(argv: list[str], given: str | None, algo: str, log_folder: str, env_id: str | None):
    """The checkpoint ``--resume`` continues: ``given`` (a file, or the newest in a folder), or the newest of
    the ``-f`` folder's ``<algo>/<env>_*`` runs that holds this algorithm and, with ``--seed``, this seed.
    Without ``--seed`` the checkpoint's seed is added to ``argv``, so the resumed run's ``args.yml`` says it.

    :raises SystemExit: when no checkpoint matches, naming those there are
    """
    from sb3_maddpg.common.persistence.checkpoints import latest_checkpoint, read_resume_state
    from sb3_maddpg.zoo.cli import dashed_env_name
    from sb3_maddpg.zoo.registration import ZOO_ALGOS

    seed_token = option_value(argv, "--seed")
    if seed_token is not None and not seed_token.isdigit():
        raise SystemExit(f"sb3-maddpg: --seed {seed_token!r}: a seed is a whole number >= 0.")
    seed = None if seed_token is None else int(seed_token)
    algorithm = ZOO_ALGOS[algo].__name__ if algo in ZOO_ALGOS else None
    try:
        if given is not None and not pathlib.Path(given).is_dir():
            checkpoint = pathlib.Path(given)
        elif given is not None:
            checkpoint = latest_checkpoint(given, algorithm=algorithm, seed=seed)
        elif env_id is None:
            raise SystemExit("sb3-maddpg: --resume needs --env (to find the run) or a checkpoint: --resume PATH.")
        else:
            folder = pathlib.Path(log_folder) / algo
            checkpoint = latest_checkpoint(folder, f"{dashed_env_name(env_id)}_*/*_steps.zip", algorithm, seed)
        saved_seed = read_resume_state(checkpoint).get("seed") if checkpoint.exists() else None
    except (FileNotFoundError, ValueError) as error:
        raise SystemExit(f"sb3-maddpg: --resume: {error}") from None
    if seed is not None and saved_seed is not None and saved_seed != seed:
        raise SystemExit(
            f"sb3-maddpg: --resume: {checkpoint} is of a run with seed {saved_seed}, not --seed {seed}: "
            "leave --seed out, or resume a run of that seed."
        )
    if seed is None and isinstance(saved_seed, int):
        argv += ["--seed", str(saved_seed)]
    print(f"sb3-maddpg: --resume continues {checkpoint} (algorithm {algorithm or algo}, seed {saved_seed}).")
    return checkpoint
