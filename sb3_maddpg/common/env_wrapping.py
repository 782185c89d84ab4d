"""What the algorithms accept as an env: a joint env, or a PettingZoo env they wrap in one.

As SB3 wraps a Gymnasium env in a ``DummyVecEnv``, :class:`~sb3_maddpg.MADDPG` (IDDPG, MATD3) wraps a
PettingZoo ``ParallelEnv`` in :class:`~sb3_maddpg.envs.JointEnv` with its defaults, and an AEC env
first in PettingZoo's ``aec_to_parallel``. The reverse mistake, a joint env given to a single-agent
algorithm (``--algo td3``), is refused by :func:`check_single_agent_algorithm`.
"""

from __future__ import annotations

import contextlib
from typing import Any

from pettingzoo.utils.env import AECEnv, ParallelEnv

from sb3_maddpg.envs.joint_env import JointEnv

MULTI_AGENT_ALGORITHMS = ("MADDPG", "IDDPG", "MATD3")


def as_joint_env(env: Any) -> Any:
    """``env`` itself, or a PettingZoo env in a :class:`~sb3_maddpg.envs.JointEnv` (an AEC env converted first).

    :raises ValueError: for an AEC env whose agents do not all act once per cycle (``aec_to_parallel``
        cannot convert it), naming the env
    """
    if isinstance(env, AECEnv):
        from pettingzoo.utils.conversions import aec_to_parallel

        try:
            env = aec_to_parallel(env)
        except (AssertionError, ValueError) as error:
            raise ValueError(
                f"{type(env).__name__} is a PettingZoo AEC env that aec_to_parallel cannot convert ({error}): the "
                "algorithms step every agent at once. Use the env's parallel_env(), or write a ParallelEnv."
            ) from error
    if isinstance(env, ParallelEnv):
        return JointEnv(env)
    return env


def check_single_agent_algorithm(algorithm: str, env: Any) -> None:
    """Refuse a joint env (one with an ``agent_spec``) for a single-agent algorithm such as TD3.

    :param algorithm: the algorithm's name (rl-zoo3's ``--algo``)
    :param env: the env, or the ``VecEnv`` of it
    :raises ValueError: naming the algorithms that train joint envs
    """
    if algorithm.upper() in MULTI_AGENT_ALGORITHMS:
        return
    try:
        spec = (
            env.get_attr("agent_spec", indices=[0])[0]
            if hasattr(env, "get_attr")
            else env.get_wrapper_attr("agent_spec")
        )
    except AttributeError:
        return
    raise ValueError(
        f"{algorithm} is a single-agent algorithm, but this env is a multi-agent joint env ({spec.describe()}): "
        f"its actions are one per agent. Train it with {', '.join(MULTI_AGENT_ALGORITHMS[:-1])} or "
        f"{MULTI_AGENT_ALGORITHMS[-1]} (--algo maddpg, iddpg or matd3)."
    )


def leave_out_unused_state(env: Any, critic_uses_state: bool) -> None:
    """Tell the joint envs of ``env`` (a ``VecEnv``) to stop calling ``state()`` when no critic reads it.

    :param env: the model's env, or ``None``
    :param critic_uses_state: whether the model's critics read the global state
    """
    if env is None or critic_uses_state or getattr(env.unwrapped, "batch", None) is not None:
        return  # a batched env computes its state for every world at once: nothing to save
    with contextlib.suppress(AttributeError):  # not a JointEnv: it has no state to leave out
        env.env_method("set_use_state", False)
