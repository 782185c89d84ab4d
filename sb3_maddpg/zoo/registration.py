"""Make MADDPG and IDDPG known to rl-zoo3, which has no plug-in mechanism for algorithms.

rl-zoo3 keeps its algorithms in the dict ``rl_zoo3.utils.ALGOS`` (the same object as
``rl_zoo3.ALGOS`` and the one ``train``, ``enjoy``, ``record_video`` and the experiment manager
import), its Optuna samplers and converters in ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER``
and ``HYPERPARAMS_CONVERTER``, and it evaluates the YAML strings ``policy_kwargs``,
``replay_buffer_class`` and ``replay_buffer_kwargs`` in the namespace of
``rl_zoo3.exp_manager`` (and ``-params`` values in that of ``rl_zoo3.utils``). :func:`register`
updates those dicts and namespaces in place, so rl-zoo3's own functions run unchanged, and makes
the experiment manager's ``EvalCallback`` a :class:`~sb3_maddpg.common.callbacks.MetricsEvalCallback`
(``--eval-freq`` evaluations then log and save the task metrics too).

The ``ALGOS`` entries build and load the classes with rl-zoo3's ``noise_type`` / ``noise_std`` noise
shaped per agent: rl-zoo3 builds it with ``action_space.shape[0]`` entries, one per agent of a
joint ``(n_agents, act_dim)`` action; each agent's std is spread over its action dims.

Where one of these internals has moved (another rl-zoo3 version), :func:`register` raises an
error that names the versions sb3-maddpg supports.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import pathlib
import re
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.noise import ActionNoise, NormalActionNoise, OrnsteinUhlenbeckActionNoise

from sb3_maddpg.common.buffers import MultiAgentReplayBuffer
from sb3_maddpg.common.callbacks import MetricsEvalCallback
from sb3_maddpg.iddpg import IDDPG
from sb3_maddpg.iddpg.policies import IDDPGPolicy
from sb3_maddpg.maddpg import MADDPG
from sb3_maddpg.maddpg.policies import MADDPGPolicy
from sb3_maddpg.matd3 import MATD3
from sb3_maddpg.zoo import samplers
from sb3_maddpg.zoo.patches import read_package_schedules_in_rl_zoo3, use_batched_envs_in_rl_zoo3

#: ``--algo`` name -> algorithm class
ZOO_ALGOS: dict[str, type[MADDPG]] = {"maddpg": MADDPG, "iddpg": IDDPG, "matd3": MATD3}

HYPERPARAMS_DIR = pathlib.Path(__file__).parent / "hyperparams"


def hyperparams_file(algo: str) -> pathlib.Path:
    """The packaged rl-zoo3 YAML file of ``algo`` (``"maddpg"`` or ``"iddpg"``)."""
    if algo not in ZOO_ALGOS:
        raise ValueError(f"sb3-maddpg ships hyperparameters for {sorted(ZOO_ALGOS)}, not {algo!r}.")
    return HYPERPARAMS_DIR / f"{algo}.yml"


def yaml_namespace() -> dict[str, Any]:
    """The names YAML and ``-params`` strings may use, besides rl-zoo3's own (``nn``, ``th``, ...)."""
    from sb3_maddpg.autoencoder import LatentEncoder  # for policy_kwargs=dict(observation_encoder=...)

    return {
        "MADDPG": MADDPG,
        "IDDPG": IDDPG,
        "MADDPGPolicy": MADDPGPolicy,
        "IDDPGPolicy": IDDPGPolicy,
        "MATD3": MATD3,
        "MultiAgentReplayBuffer": MultiAgentReplayBuffer,
        "LatentEncoder": LatentEncoder,
    }


def per_agent_noise(action_noise: ActionNoise | None, action_space: spaces.Space | None) -> ActionNoise | None:
    """rl-zoo3's ``noise_type`` / ``noise_std`` noise, shaped like a joint ``(n_agents, act_dim)`` action.

    rl-zoo3 builds ``NormalActionNoise`` or ``OrnsteinUhlenbeckActionNoise`` with
    ``action_space.shape[0]`` entries: one per agent here. Each agent's mean and std are spread
    over its action dims. Any other noise (one already shaped like the action) is returned as it is.

    :param action_noise: the noise rl-zoo3 built, or ``None``
    :param action_space: the joint action space of the env
    """
    if action_noise is None or not isinstance(action_space, spaces.Box) or len(action_space.shape) != 2:
        return action_noise
    if not isinstance(action_noise, (NormalActionNoise, OrnsteinUhlenbeckActionNoise)):
        return action_noise
    shape = action_space.shape
    if np.shape(action_noise._mu) != shape[:1]:
        return action_noise
    mean = np.repeat(np.asarray(action_noise._mu, dtype=np.float32)[:, None], shape[1], axis=1)
    sigma = np.repeat(np.asarray(action_noise._sigma, dtype=np.float32)[:, None], shape[1], axis=1)
    if isinstance(action_noise, OrnsteinUhlenbeckActionNoise):
        return OrnsteinUhlenbeckActionNoise(mean, sigma, theta=action_noise._theta, dt=action_noise._dt)
    return NormalActionNoise(mean, sigma)


class _ZooAlgo:
    """The ``ALGOS`` entry ``train`` sees: the class, with rl-zoo3's action noise shaped per agent.

    rl-zoo3 calls the entry to build a model and its ``load`` to continue training (``-i``), both
    with the ``action_noise`` that ``noise_type`` / ``noise_std`` made; :func:`per_agent_noise`
    shapes it. The model is a plain instance of the class.
    """

    def __init__(self, algo_class: type[MADDPG]) -> None:
        self.algo_class = algo_class
        self.__name__ = algo_class.__name__

    def __call__(self, *args: Any, env: Any = None, action_noise: ActionNoise | None = None, **kwargs: Any) -> MADDPG:
        action_space = getattr(env, "action_space", None)
        return self.algo_class(*args, env=env, action_noise=per_agent_noise(action_noise, action_space), **kwargs)

    def load(self, path: str | pathlib.Path, env: Any = None, **kwargs: Any) -> MADDPG:
        if "action_noise" in kwargs:
            kwargs["action_noise"] = per_agent_noise(kwargs["action_noise"], getattr(env, "action_space", None))
        return self.algo_class.load(path, env=env, **kwargs)


class _PlaybackLoader(_ZooAlgo):
    """The ``ALGOS`` entry ``enjoy`` and ``record_video`` see: loads with a one-transition replay buffer.

    rl-zoo3 passes ``buffer_size=1`` only to the off-policy algorithms it knows; without it a
    model is loaded with its training-size buffer (a 1e6-transition reservation, committed
    lazily by Linux but counted by overcommit limits and by SB3's memory check). Playing a
    trained agent never touches the buffer. The loaded model is a plain instance of the class.
    """

    def load(self, path: str | pathlib.Path, env: Any = None, **kwargs: Any) -> MADDPG:
        kwargs.setdefault("buffer_size", 1)
        return super().load(path, env=env, **kwargs)


def zoo_eval_callback(eval_env: Any, **kwargs: Any) -> MetricsEvalCallback:
    """rl-zoo3's ``--eval-freq`` callback: a :class:`MetricsEvalCallback` that evaluates as ``EvalCallback`` does.

    The experiment manager calls ``EvalCallback(eval_env, callback_on_new_best=..., ...)``; the
    evaluations are rl-zoo3's (no evaluation before training, no reseeding, printed), with the
    task metrics logged as ``eval/<metric>`` and written to ``evaluations.npz``.
    """
    kwargs = {"seed": None, "evaluate_at_start": False, "verbose": 1, **kwargs}
    return MetricsEvalCallback(eval_env, **kwargs)


def supported_rl_zoo3() -> str:
    """The rl-zoo3 versions sb3-maddpg supports: the specifier of its ``rl_zoo3`` requirement."""
    try:
        requirements = importlib.metadata.requires("sb3-maddpg") or []
    except importlib.metadata.PackageNotFoundError:
        requirements = []
    for requirement in requirements:
        match = re.match(r"\s*rl[-_.]?zoo3\s*([^;]*)", requirement, re.IGNORECASE)
        if match and match.group(1).strip():
            # Lower bounds first (">=2.9.2,<2.10"): the metadata may list the clauses in any order.
            clauses = [clause.strip() for clause in match.group(1).split(",") if clause.strip()]
            return ",".join(sorted(clauses, key=lambda clause: not clause.startswith(">")))
    return "(see the zoo extra of setup.cfg)"


_MISSING = object()


def _zoo_internal(module_name: str, name: str, kind: type = object) -> Any:
    """``module_name.name``, an rl-zoo3 internal that :func:`register` updates; a clear error where it moved."""
    try:
        value = getattr(importlib.import_module(module_name), name, _MISSING)
    except ImportError:
        value = _MISSING
    if value is _MISSING or not isinstance(value, kind):
        try:
            installed = importlib.metadata.version("rl_zoo3")
        except importlib.metadata.PackageNotFoundError:
            installed = "?"
        supported = supported_rl_zoo3()
        raise RuntimeError(
            f"sb3-maddpg registers its algorithms through rl-zoo3's {module_name}.{name}, which the installed "
            f"rl-zoo3 {installed} does not have (or not as a {kind.__name__}): sb3-maddpg supports rl-zoo3 "
            f"{supported}. Install a supported version: pip install 'rl_zoo3{supported}'."
        )
    return value


def register(playback: bool = False) -> None:
    """Register MADDPG and IDDPG, their samplers and converters, and our names with rl-zoo3. Idempotent.

    :param playback: register loaders that skip the replay buffer (for ``enjoy`` and
        ``record_video``, which only predict) instead of the entries that build the classes
    """
    algos = _zoo_internal("rl_zoo3.utils", "ALGOS", dict)
    samplers_table = _zoo_internal("rl_zoo3.hyperparams_opt", "HYPERPARAMS_SAMPLER", dict)
    converters_table = _zoo_internal("rl_zoo3.hyperparams_opt", "HYPERPARAMS_CONVERTER", dict)
    _zoo_internal("rl_zoo3.exp_manager", "EvalCallback")  # replaced: the experiment manager builds it by this name
    _zoo_internal("rl_zoo3.exp_manager", "ExperimentManager", type)
    import rl_zoo3.exp_manager
    import rl_zoo3.utils

    for name, algo_class in ZOO_ALGOS.items():
        algos[name] = _PlaybackLoader(algo_class) if playback else _ZooAlgo(algo_class)
    samplers_table.update(maddpg=samplers.sample_maddpg_params, iddpg=samplers.sample_iddpg_params)
    samplers_table["matd3"] = samplers.sample_matd3_params
    converters_table.update(maddpg=samplers.convert_maddpg_params, iddpg=samplers.convert_iddpg_params)
    converters_table["matd3"] = samplers.convert_maddpg_params
    use_batched_envs_in_rl_zoo3()  # YAML n_envs: 16 gets one batched VecEnv where the id has one
    read_package_schedules_in_rl_zoo3(ZOO_ALGOS)  # learning_rate: lin_1e-3_1e-4
    names = yaml_namespace()
    vars(rl_zoo3.exp_manager).update(names, EvalCallback=zoo_eval_callback)
    vars(rl_zoo3.utils).update(names)
