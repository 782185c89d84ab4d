"""Checkpoints a killed run resumes from, with nothing lost.

:class:`ResumableCheckpointCallback` (SB3's ``CheckpointCallback``, completed) writes, every
``save_freq`` steps, the model (with its optimizers, ``num_timesteps`` and ``_n_updates``), the
replay buffer, and a resume state: the RNG states (Python, NumPy, torch, the action space's),
the action noise (in the model), ``VecNormalize``'s statistics, and what rebuilds the envs' state:
for each single env the RNG states before the current episode's reset and the actions since
(:class:`EpisodeRecorder`), for a batched VecEnv (``n_envs`` > 1 of ``sb3_maddpg.make_vec_env``)
its state itself (:mod:`~sb3_maddpg.common.persistence.batch_state`). Each file is written atomically; stale
temporaries of killed writes are removed at the next save and at resume.

:func:`resume` loads the latest checkpoint onto a fresh env and :func:`learn_to` trains to the
same total budget::

    model = resume("logs/checkpoints", make_vec_env(...))
    learn_to(model, 100_000, callback=ResumableCheckpointCallback(1000, "logs/checkpoints"))

A checkpoint is taken where SB3's loop is in a consistent state: at the start of the rollout after
the step that reached ``save_freq`` (SB3 calls ``on_step`` before it stores that step's transition),
after that rollout's gradient steps. A run resumed from it takes the same steps with the same
random numbers as the uninterrupted run: ``num_timesteps``, ``_n_updates`` and the final
parameters are bit-identical when every env replays its episode exactly (envs whose ``step``
depends only on the action and the env's own NumPy generators, as all of this package's do), or
the batched VecEnv's state is restored.
"""

from __future__ import annotations

import copy
import json
import pathlib
import random
import re
import warnings
import weakref
import zipfile
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import MaybeCallback

from sb3_maddpg.common.persistence.batch_state import batched_env_state, restore_batched_env
from sb3_maddpg.common.persistence.episodes import (
    add_episode_recorders,
    base_vec_env,
    expected_obs,
    generator_state,
    set_generator_state,
    show_last_obs,
    start_new_episodes,
)
from sb3_maddpg.common.persistence.files import parse_json, remove_stale_temporaries, with_suffix
from sb3_maddpg.common.persistence.model_files import algorithm_named, save
from sb3_maddpg.common.persistence.normalization import set_vec_normalize_statistics, vec_normalize_statistics
from sb3_maddpg.common.persistence.plain import MANIFEST_MEMBER, from_plain, to_plain
from sb3_maddpg.common.vec_env import BatchedVecEnv

#: The zip member of a checkpoint that holds its resume state.
RESUME_MEMBER = "sb3_maddpg_resume.json"
#: Resumed models' action noise as saved (SB3's learn() resets the model's own).
_RESUMED_NOISE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_STEPS = re.compile(r"_(\d+)_steps\.zip$")


# -- the resume state ---------------------------------------------------------------------------------
def resume_state(model: BaseAlgorithm) -> dict[str, Any]:
    """What a checkpoint holds besides the model file: RNG states, env records (or a batched env's
    state), VecNormalize's statistics."""
    venv = base_vec_env(model.get_env())
    batched = isinstance(venv, BatchedVecEnv)
    records = venv.env_method("episode_record") if not batched and add_episode_recorders(model) else None
    state: dict[str, Any] = {
        "num_timesteps": model.num_timesteps,
        "n_updates": model._n_updates,
        "total_timesteps": model._total_timesteps,
        "python_random": to_plain(random.getstate()),
        "numpy_random": to_plain(np.random.get_state(legacy=False)),  # noqa: NPY002 - SB3 uses the global one
        "torch_random": to_plain(th.get_rng_state()),
        "torch_cuda_random": to_plain(th.cuda.get_rng_state_all()) if th.cuda.is_available() else None,
        "action_space_random": generator_state(model.action_space.np_random),
        "env_episodes": records,
        "rollout_sub_policies": to_plain(getattr(model, "_rollout_sub_policies", None)),
    }
    if batched:
        state["batched_env"] = batched_env_state(venv)
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        state["vec_normalize"] = vec_normalize_statistics(vec_normalize)
    return state


def _restore_random_states(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    python_state = from_plain(state["python_random"])
    random.setstate((python_state[0], tuple(python_state[1]), python_state[2]))
    np.random.set_state(from_plain(state["numpy_random"]))  # noqa: NPY002
    th.set_rng_state(from_plain(state["torch_random"]))
    if state.get("torch_cuda_random") is not None and th.cuda.is_available():
        th.cuda.set_rng_state_all(from_plain(state["torch_cuda_random"]))
    set_generator_state(model.action_space.np_random, state["action_space_random"])


def _replay_envs(model: BaseAlgorithm, state: dict[str, Any]) -> None:
    """Bring each env to its checkpointed state; warn where that cannot be exact."""
    venv, records = base_vec_env(model.get_env()), state["env_episodes"]
    if isinstance(venv, BatchedVecEnv):
        restore_batched_env(model, state.get("batched_env"))
        return
    if records is None or not add_episode_recorders(model) or len(records) != venv.num_envs:
        start_new_episodes(
            model,
            "The checkpoint has no episode record of every env (a VecEnv made without EpisodeRecorder, a batched "
            "VecEnv, or another number of envs)",
        )
        return
    expected = expected_obs(model)
    for i, record in enumerate(records):
        ((obs, replayed),) = venv.env_method("replay_episode", record, indices=[i])
        if not (replayed and np.array_equal(obs, expected[i])):
            warnings.warn(
                f"Env {i} could not be brought back to its checkpointed state (an unseeded first episode, an "
                "episode too long to record, or an env drawing random numbers the recorder does not see): "
                "the resumed run goes on from the env's state, but is not bit-identical.",
                stacklevel=3,
            )
            show_last_obs(model, i, obs)  # the model's last observation is what the env shows
    venv._reset_seeds()  # load() seeded the VecEnv for a reset that the replay made instead


# -- writing and finding checkpoints -------------------------------------------------------------------------
def save_checkpoint(model: BaseAlgorithm, path: str | pathlib.Path, replay_buffer_path: str | pathlib.Path | None):
    """Write a resumable checkpoint: the replay buffer first, then the model file with the resume
    state (the model file, renamed into place last, marks the checkpoint complete).

    :param model: the model
    :param path: the model file (``.zip``)
    :param replay_buffer_path: the replay buffer file (``None``: no buffer, and a resumed run starts
        with an empty one)
    """
    path = with_suffix(path, "zip")
    state = resume_state(model)
    if replay_buffer_path is not None:
        replay_buffer_path = with_suffix(replay_buffer_path, "pkl")
        model.save_replay_buffer(replay_buffer_path)
        state["replay_buffer"] = replay_buffer_path.name
    save(model, path, extra_members={RESUME_MEMBER: json.dumps(state).encode()})


def read_resume_state(path: str | pathlib.Path) -> dict[str, Any]:
    """The resume state of a checkpoint, with the algorithm and the seed its model records.

    :raises ValueError: for a model file that is not a resumable checkpoint
    """
    with zipfile.ZipFile(path) as zf:
        if RESUME_MEMBER not in zf.namelist():
            raise ValueError(
                f"{path} is a model file but not a resumable checkpoint (no replay buffer, RNG or env state): "
                "write checkpoints with sb3_maddpg.common.persistence.ResumableCheckpointCallback "
                "(`sb3-maddpg train --save-freq N` does)."
            )
        state = parse_json(zf.read(RESUME_MEMBER), f"{path} (member {RESUME_MEMBER!r})")
        state["algorithm"] = parse_json(zf.read(MANIFEST_MEMBER), f"{path} (its manifest)").get("algorithm")
        state["seed"] = parse_json(zf.read("data"), f"{path} (member 'data')").get("seed")
    return state


def _buffer_problem(path: pathlib.Path) -> str | None:
    """Why the replay buffer file at ``path`` cannot be read back (``None``: its zip and checksums are sound)."""
    try:
        with zipfile.ZipFile(path) as zf:
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError, EOFError) as error:
        return f"{type(error).__name__}: {error}"
    return None if bad is None else f"its member {bad!r} fails its checksum"


def _candidates(folder: pathlib.Path, pattern: str) -> list[tuple[pathlib.Path, dict[str, Any]]]:
    """The complete resumable checkpoints under ``folder``, newest first (by write time, then steps)."""
    found = []
    for path in folder.glob(pattern):
        try:
            state = read_resume_state(path)
        except (ValueError, zipfile.BadZipFile, OSError, KeyError, AttributeError, TypeError):
            continue
        if state.get("replay_buffer") and not (path.parent / state["replay_buffer"]).exists():
            continue  # its buffer was pruned (keep_replay_buffers)
        match = _STEPS.search(path.name)
        found.append(((path.stat().st_mtime_ns, int(match.group(1)) if match else 0, str(path)), path, state))
    return [(path, state) for _, path, state in sorted(found, key=lambda item: item[0], reverse=True)]


def latest_checkpoint(
    folder: str | pathlib.Path, pattern: str = "**/*_steps.zip", algorithm: str | None = None, seed: int | None = None
) -> pathlib.Path:
    """The newest complete resumable checkpoint in ``folder`` or its sub-folders (by write time, then steps)
    whose replay buffer is readable; a corrupt newer one is passed over with a warning.

    :param folder: where to look
    :param pattern: the checkpoints' glob pattern, relative to ``folder``
    :param algorithm: only checkpoints of this algorithm (its class name, ``"MADDPG"``)
    :param seed: only checkpoints of runs with this seed
    :raises FileNotFoundError: when there is none (naming the checkpoints that did not match)
    """
    candidates = _candidates(pathlib.Path(folder), pattern)
    matching = [
        (path, state)
        for path, state in candidates
        if (algorithm is None or state.get("algorithm") == algorithm) and (seed is None or state.get("seed") == seed)
    ]
    for path, state in matching:
        problem = _buffer_problem(path.parent / state["replay_buffer"]) if state.get("replay_buffer") else None
        if problem is None:
            return path
        warnings.warn(
            f"The replay buffer of {path} ({state['replay_buffer']}) cannot be read ({problem}): "
            "trying the previous checkpoint.",
            stacklevel=2,
        )
    others = ", ".join(f"{path} ({state.get('algorithm')}, seed {state.get('seed')})" for path, state in candidates[:5])
    wanted = " and ".join(
        part for part in (algorithm and f"algorithm {algorithm}", seed is not None and f"seed {seed}") if part
    )
    raise FileNotFoundError(
        f"No resumable checkpoint{' of ' + wanted if wanted else ''} with a readable replay buffer under {folder}"
        + (f" (there are: {others})" if others else "")
        + ": train with ResumableCheckpointCallback (`sb3-maddpg train --save-freq N`) to write them, or name "
        "the checkpoint to resume."
    )


def resume(
    path: str | pathlib.Path,
    env: Any,
    algorithm: type[BaseAlgorithm] | None = None,
    device: th.device | str = "auto",
    allow_pickle: bool | None = None,
    **kwargs: Any,
) -> BaseAlgorithm:
    """Load a checkpoint (or the latest one in a folder) onto a fresh env, as it was when saved.

    Then train with :func:`learn_to`: the step count goes on from the checkpoint, and
    ``learning_starts`` is not repeated. (``model.learn(n, reset_num_timesteps=False)`` does the
    same, except that SB3's ``learn`` resets the action noise, which changes the run when the
    noise has a state: Ornstein-Uhlenbeck.)

    :param path: a checkpoint written by :class:`ResumableCheckpointCallback`, or a folder of them
    :param env: the training env, made as for the interrupted run (same VecEnv kind and count)
    :param algorithm: the class (default: the one the checkpoint records, among the imported algorithms)
    :param device: the torch device
    :param allow_pickle: :meth:`~sb3_maddpg.maddpg.MADDPG.load`'s opt-in (needed only for entries
        without a plain form)
    :param kwargs: more :meth:`~sb3_maddpg.maddpg.MADDPG.load` arguments (``tensorboard_log``, ...)
    """
    path = pathlib.Path(path)
    if path.is_dir():
        remove_stale_temporaries(path)
        path = latest_checkpoint(path)
    remove_stale_temporaries(path.parent)
    state = read_resume_state(path)
    if algorithm is None:
        algorithm = algorithm_named(state["algorithm"])  # the algorithms register themselves when defined
        if algorithm is None:
            raise ValueError(
                f"{path} holds a {state['algorithm']} model: pass its class as algorithm= (or import it first)."
            )
    model = algorithm.load(path, env=env, device=device, force_reset=False, allow_pickle=allow_pickle, **kwargs)
    if state.get("replay_buffer"):
        if not (path.parent / state["replay_buffer"]).exists():
            raise FileNotFoundError(
                f"The replay buffer of {path} ({state['replay_buffer']}) is gone (keep_replay_buffers prunes old "
                "ones): resume from a newer checkpoint, e.g. resume(folder) picks the latest complete one."
            )
        model.load_replay_buffer(path.parent / state["replay_buffer"], allow_pickle=allow_pickle)
    if state.get("rollout_sub_policies") is not None:
        model._rollout_sub_policies = from_plain(state["rollout_sub_policies"])
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None and "vec_normalize" in state:
        set_vec_normalize_statistics(vec_normalize, state["vec_normalize"], source=str(path))
    _replay_envs(model, state)
    _restore_random_states(model, state)  # last: loading and replaying may draw from the global generators
    if model.action_noise is not None:  # SB3's learn() resets it: learn_to puts the saved state back
        _RESUMED_NOISE[model] = copy.deepcopy(model.action_noise)
    return model


class _RestoreActionNoise(BaseCallback):
    """Puts a resumed model's action noise back after ``learn()`` reset it (an Ornstein-Uhlenbeck
    noise carries its last value from step to step)."""

    def __init__(self, noise: ActionNoise) -> None:
        super().__init__()
        self.noise = noise

    def _on_training_start(self) -> None:
        self.model.action_noise = self.noise

    def _on_step(self) -> bool:
        return True


def learn_to(model: BaseAlgorithm, total_timesteps: int, callback: MaybeCallback = None, **kwargs: Any):
    """Train a resumed model until ``num_timesteps`` reaches ``total_timesteps`` (the run's budget).

    :param model: a model from :func:`resume` (or any model: a fresh one trains the whole budget)
    :param total_timesteps: the total budget of the run, counted from its first step
    :param callback: SB3 callbacks
    :param kwargs: more ``learn`` arguments (``log_interval``, ``tb_log_name``, ``progress_bar``)
    """
    remaining = total_timesteps - model.num_timesteps
    if remaining <= 0:
        return model
    noise = _RESUMED_NOISE.pop(model, None)
    if noise is not None:
        callbacks = callback if isinstance(callback, list) else [] if callback is None else [callback]
        callback = [_RestoreActionNoise(noise), *callbacks]
    return model.learn(remaining, callback=callback, reset_num_timesteps=model.num_timesteps == 0, **kwargs)


class ResumableCheckpointCallback(CheckpointCallback):
    """SB3's ``CheckpointCallback``, with everything a killed run needs to resume (see the module).

    Checkpoints are named as SB3's (``{name_prefix}_{steps}_steps.zip`` and
    ``{name_prefix}_replay_buffer_{steps}_steps.pkl``), so rl-zoo3's ``enjoy --load-checkpoint``
    finds them; the schedule follows ``num_timesteps``, so a resumed run keeps it.

    :param save_freq: save every ``save_freq`` calls (steps of the VecEnv, as SB3's)
    :param save_path: the folder
    :param name_prefix: the file names' prefix
    :param save_replay_buffer: save the replay buffer too (without it a resumed run starts empty)
    :param save_vecnormalize: also write SB3's ``vecnormalize`` file (the statistics are in the
        checkpoint anyway)
    :param keep_replay_buffers: keep the replay buffers of only the newest checkpoints (``None``:
        all); older model files are kept
    :param verbose: 0 silent, 2 a line per checkpoint
    """

    def __init__(
        self,
        save_freq: int,
        save_path: str,
        name_prefix: str = "rl_model",
        save_replay_buffer: bool = True,
        save_vecnormalize: bool = False,
        keep_replay_buffers: int | None = 2,
        verbose: int = 0,
    ) -> None:
        super().__init__(save_freq, save_path, name_prefix, save_replay_buffer, save_vecnormalize, verbose)
        self.keep_replay_buffers = keep_replay_buffers
        self._pending = False
        self._saved_buffers: list[pathlib.Path] = []

    def _init_callback(self) -> None:
        super()._init_callback()
        remove_stale_temporaries(self.save_path)
        if not add_episode_recorders(self.model):
            warnings.warn(
                "The VecEnv's envs do not record their episodes (make it with wrapper_class=EpisodeRecorder): "
                "checkpoints will resume, but not bit-identically.",
                stacklevel=2,
            )

    def _on_step(self) -> bool:
        if (self.model.num_timesteps // self.model.n_envs) % self.save_freq == 0:
            self._pending = True  # SB3 has not stored this step yet: save when it has
        return True

    def _on_rollout_start(self) -> None:
        if self._pending:
            self.save()

    def _on_training_end(self) -> None:
        if self._pending:
            self.save()

    def save(self) -> pathlib.Path:
        """Write a checkpoint now (the callback calls it at consistent points only)."""
        self._pending = False
        path = pathlib.Path(self._checkpoint_path(extension="zip"))
        buffer_path = None
        if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
            buffer_path = pathlib.Path(self._checkpoint_path("replay_buffer_", extension="pkl"))
        save_checkpoint(self.model, path, buffer_path)
        if self.save_vecnormalize and self.model.get_vec_normalize_env() is not None:
            self.model.get_vec_normalize_env().save(self._checkpoint_path("vecnormalize_", extension="pkl"))
        if buffer_path is not None:
            self._saved_buffers.append(buffer_path)
            while self.keep_replay_buffers is not None and len(self._saved_buffers) > self.keep_replay_buffers:
                self._saved_buffers.pop(0).unlink(missing_ok=True)
        if self.verbose >= 2:
            print(f"Saving a resumable checkpoint to {path}")
        return path
