"""Make MADDPG and IDDPG known to rl-zoo3, which has no plug-in mechanism for algorithms.

rl-zoo3 keeps its algorithms in the dict ``rl_zoo3.utils.ALGOS`` (the same object as
``rl_zoo3.ALGOS`` and the one ``train``, ``enjoy``, ``record_video`` and the experiment manager
import), its Optuna samplers and converters in ``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER``
and ``HYPERPARAMS_CONVERTER``, and it evaluates the YAML strings ``policy_kwargs``,
``replay_buffer_class`` and ``replay_buffer_kwargs`` in the namespace of
``rl_zoo3.exp_manager`` (and ``-params`` values in that of ``rl_zoo3.utils``). :func:`register`
updates those dicts and namespaces in place, so rl-zoo3's own functions run unchanged.
"""

from __future__ import annotations

import pathlib
from typing import Any

from sb3_maddpg.common.buffers import MultiAgentReplayBuffer
from sb3_maddpg.iddpg import IDDPG
from sb3_maddpg.iddpg.policies import IDDPGPolicy
from sb3_maddpg.maddpg import MADDPG
from sb3_maddpg.maddpg.policies import MADDPGPolicy
from sb3_maddpg.matd3 import MATD3
from sb3_maddpg.matd3.policies import MATD3Policy
from sb3_maddpg.zoo import samplers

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
    from sb3_maddpg.common.autoencoder import LatentEncoder  # for policy_kwargs=dict(observation_encoder=...)

    return {
        "MADDPG": MADDPG,
        "IDDPG": IDDPG,
        "MADDPGPolicy": MADDPGPolicy,
        "IDDPGPolicy": IDDPGPolicy,
        "MATD3": MATD3,
        "MATD3Policy": MATD3Policy,
        "MultiAgentReplayBuffer": MultiAgentReplayBuffer,
        "LatentEncoder": LatentEncoder,
    }


class _PlaybackLoader:
    """The ``ALGOS`` entry ``enjoy`` and ``record_video`` see: loads with a one-transition replay buffer.

    rl-zoo3 passes ``buffer_size=1`` only to the off-policy algorithms it knows; without it a
    model is loaded with its training-size buffer (a 1e6-transition reservation, committed
    lazily by Linux but counted by overcommit limits and by SB3's memory check). Playing a
    trained agent never touches the buffer. The loaded model is a plain instance of the class.
    """

    def __init__(self, algo_class: type[MADDPG]) -> None:
        self.algo_class = algo_class
        self.__name__ = algo_class.__name__

    def load(self, path: str | pathlib.Path, env: Any = None, **kwargs: Any) -> MADDPG:
        kwargs.setdefault("buffer_size", 1)
        return self.algo_class.load(path, env=env, **kwargs)


def register(playback: bool = False) -> None:
    """Register MADDPG and IDDPG, their samplers and converters, and our names with rl-zoo3. Idempotent.

    :param playback: register loaders that skip the replay buffer (for ``enjoy`` and
        ``record_video``, which only predict) instead of the classes
    """
    import rl_zoo3.exp_manager
    import rl_zoo3.hyperparams_opt
    import rl_zoo3.utils

    for name, algo_class in ZOO_ALGOS.items():
        rl_zoo3.utils.ALGOS[name] = _PlaybackLoader(algo_class) if playback else algo_class  # type: ignore[assignment]
    rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER.update(
        maddpg=samplers.sample_maddpg_params, iddpg=samplers.sample_iddpg_params
    )
    rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER["matd3"] = samplers.sample_matd3_params
    rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER.update(
        maddpg=samplers.convert_maddpg_params, iddpg=samplers.convert_iddpg_params
    )
    rl_zoo3.hyperparams_opt.HYPERPARAMS_CONVERTER["matd3"] = samplers.convert_maddpg_params
    names = yaml_namespace()
    vars(rl_zoo3.exp_manager).update(names)
    vars(rl_zoo3.utils).update(names)
