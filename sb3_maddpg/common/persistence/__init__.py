"""Saving, loading, checkpoints and resume, behind four functions.

- :func:`save` and :func:`load`: a model file, SB3's zip with plain-data forms of its pickled entries
  beside them, written atomically and read once, within limits, running no code from the file
  unless asked to (:mod:`~sb3_maddpg.common.persistence.model_files`);
- :func:`save_checkpoint` and :func:`resume`: a checkpoint a killed run resumes from bit-identically,
  the model file with its replay buffer, RNG and env states
  (:mod:`~sb3_maddpg.common.persistence.checkpoints`; :func:`learn_to` trains a resumed model to
  its run's budget, :class:`ResumableCheckpointCallback` writes the checkpoints).

The algorithms' ``save`` and ``load`` and the checkpoint callback call these. A model class
declares what it adds to a saved file once, in ``saved_attributes`` (:class:`SavedAttributes`).
Beneath: the plain forms and the class allowlist (:mod:`~sb3_maddpg.common.persistence.plain`),
bounded reads and atomic writes (:mod:`~sb3_maddpg.common.persistence.files`), replay-buffer files
(:mod:`~sb3_maddpg.common.persistence.replay_buffers`), ``VecNormalize``'s statistics
(:mod:`~sb3_maddpg.common.persistence.normalization`), and the envs' states at a checkpoint
(:mod:`~sb3_maddpg.common.persistence.episodes`, :mod:`~sb3_maddpg.common.persistence.batch_state`).
"""

from sb3_maddpg.common.persistence.checkpoints import (
    ResumableCheckpointCallback,
    latest_checkpoint,
    learn_to,
    resume,
    save_checkpoint,
)
from sb3_maddpg.common.persistence.files import LIMITS, LoadLimits
from sb3_maddpg.common.persistence.model_files import SavedAttributes, load, save
from sb3_maddpg.common.persistence.plain import ALLOW_PICKLE_ENV_VAR, PickleRequiredError, register_safe_class

__all__ = [
    "ALLOW_PICKLE_ENV_VAR",
    "LIMITS",
    "LoadLimits",
    "PickleRequiredError",
    "ResumableCheckpointCallback",
    "SavedAttributes",
    "latest_checkpoint",
    "learn_to",
    "load",
    "register_safe_class",
    "resume",
    "save",
    "save_checkpoint",
]
