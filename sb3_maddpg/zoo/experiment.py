"""rl-zoo3's ``ExperimentManager`` with resumable checkpoints, the right replay buffer and step counts that go on.

``sb3-maddpg train`` runs rl-zoo3's ``train`` with this class in place of rl-zoo3's own:

- ``--save-freq N`` writes :class:`~sb3_maddpg.common.persistence.ResumableCheckpointCallback`
  checkpoints (model, optimizers, replay buffer, RNG and env states) instead of model-only ones;
- ``--resume`` (see :mod:`sb3_maddpg.zoo.cli`) loads the latest one with
  :func:`~sb3_maddpg.common.persistence.resume` and trains to the same total budget (``-n``);
- ``-i model.zip`` loads the replay buffer saved with that model (a checkpoint's own, or
  ``replay_buffer.pkl`` when it was saved at the same step), never another, and goes on counting
  steps from the model's, so ``learning_starts`` is not repeated (``-n`` more steps, as rl-zoo3);
- ``normalize``: the ``VecNormalize`` statistics are saved as plain data too (``vecnormalize.json``
  beside rl-zoo3's ``vecnormalize.pkl``, :mod:`~sb3_maddpg.common.persistence.normalization`), which
  ``sb3-maddpg enjoy``, ``record_video`` and ``train -i`` read without unpickling.
"""

from __future__ import annotations

import pathlib
import re
from typing import Any

from rl_zoo3 import exp_manager
from rl_zoo3.utils import ALGOS
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import CheckpointCallback
from stable_baselines3.common.vec_env import VecEnv

from sb3_maddpg.common.env_wrapping import check_single_agent_algorithm
from sb3_maddpg.common.persistence import ResumableCheckpointCallback, learn_to, resume
from sb3_maddpg.common.persistence.normalization import plain_path, write_vec_normalize
from sb3_maddpg.zoo.registration import ZOO_ALGOS


def own_replay_buffer(model_path: str | pathlib.Path) -> pathlib.Path:
    """The replay buffer file saved with a model: ``<prefix>_replay_buffer_<n>_steps.pkl`` beside a
    checkpoint ``<prefix>_<n>_steps.zip``, else the run's ``replay_buffer.pkl``."""
    path = pathlib.Path(model_path)
    checkpoint = re.fullmatch(r"(.*)_(\d+)_steps", path.stem)
    if checkpoint is not None:
        own = path.with_name(f"{checkpoint.group(1)}_replay_buffer_{checkpoint.group(2)}_steps.pkl")
        if own.exists():
            return own
    return path.with_name("replay_buffer.pkl")


class ExperimentManager(exp_manager.ExperimentManager):
    """rl-zoo3's experiment manager (all its arguments), plus:

    :param resume_from: a resumable checkpoint to continue from (``-i`` names it too)
    """

    def __init__(self, *args: Any, resume_from: str | pathlib.Path | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.resume_from = resume_from

    def create_envs(self, n_envs: int, eval_env: bool = False, no_log: bool = False) -> VecEnv:
        """rl-zoo3's envs, the eval env with the YAML's ``env_kwargs`` as the training env's (``reward_team``);
        a joint env for a single-agent algorithm (``--algo td3``) is refused, naming ours."""
        if eval_env and self._eval_env_kwargs_args is None:
            # rl-zoo3 means the YAML's env_kwargs for the eval env too, but keeps the (empty) command line's.
            self.eval_env_kwargs = self.env_kwargs
        env = super().create_envs(n_envs, eval_env=eval_env, no_log=no_log)
        check_single_agent_algorithm(self.algo, env)
        return env

    def create_callbacks(self) -> None:
        super().create_callbacks()
        if self.algo not in ZOO_ALGOS:
            return
        self.callbacks = [
            ResumableCheckpointCallback(cb.save_freq, cb.save_path, cb.name_prefix, verbose=cb.verbose)
            if type(cb) is CheckpointCallback
            else cb
            for cb in self.callbacks
        ]

    def save_trained_model(self, model: BaseAlgorithm) -> None:
        super().save_trained_model(model)
        vec_normalize = model.get_vec_normalize_env()
        if self.normalize and vec_normalize is not None:
            write_vec_normalize(vec_normalize, plain_path(pathlib.Path(self.params_path) / "vecnormalize.pkl"))

    def _load_pretrained_agent(self, hyperparams: dict[str, Any], env: VecEnv) -> BaseAlgorithm:
        algorithm = ALGOS[self.algo]
        if self.resume_from is not None:
            if self.algo not in ZOO_ALGOS:
                raise ValueError(f"--resume needs --algo {' or '.join(ZOO_ALGOS)}, not {self.algo!r}.")
            print(f"Resuming from {self.resume_from}")
            logging = dict(tensorboard_log=self.tensorboard_log, verbose=self.verbose)
            return resume(self.resume_from, env, algorithm, self.device, **logging)
        print("Loading pretrained agent")
        hyperparams = {key: value for key, value in hyperparams.items() if key not in ("policy", "policy_kwargs")}
        model = algorithm.load(
            self.trained_agent,
            env=env,
            seed=self.seed,
            tensorboard_log=self.tensorboard_log,
            verbose=self.verbose,
            device=self.device,
            **hyperparams,
        )
        buffer = own_replay_buffer(self.trained_agent)
        if buffer.exists():
            print(f"Loading replay buffer {buffer}")
            model.load_replay_buffer(buffer)  # refuses a buffer saved at another step than the model
        return model

    def learn(self, model: BaseAlgorithm) -> None:
        if not self.continue_training:
            super().learn(model)
            return
        # rl-zoo3 would call learn(n_timesteps) and count from 0 again, repeating learning_starts.
        kwargs: dict[str, Any] = {"callback": self.callbacks or None}
        if self.log_interval != -1:
            kwargs["log_interval"] = self.log_interval if self.log_interval > -1 else None
        try:
            if self.resume_from is not None:  # to the same total budget
                learn_to(model, self.n_timesteps, **kwargs)
            else:  # -i: n_timesteps more
                model.learn(self.n_timesteps, reset_num_timesteps=False, **kwargs)
        except KeyboardInterrupt:  # as rl-zoo3: save the model when interrupted
            pass
        finally:
            if self.callbacks:
                self.callbacks[0].on_training_end()
            model.env.close()
