"""Argument checks of MADDPG and IDDPG: bad settings fail at once, with the fix in the message.

SB3 checks few of its hyperparameters, and several bad values train silently wrong instead of
failing (a negative ``max_grad_norm`` ascends the gradient, ``batch_size=0`` logs NaN losses, a
temperature schedule that reaches 0 fails after the last env step). Every constructor and
``learn`` argument is checked here when it is given; a schedule is evaluated at
:data:`SCHEDULE_PROBES` points of the remaining progress, from 1 to 0 (both ends included).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.type_aliases import TrainFreq

from sb3_maddpg.common.buffers import MultiAgentReplayBuffer
from sb3_maddpg.common.gumbel import check_estimator
from sb3_maddpg.common.schedules import make_schedule

#: SB3's action noises that ``noise_type`` names.
NOISE_TYPES = ("normal", "ornstein-uhlenbeck")
#: The algorithms' options that are booleans (``"no"`` would be truthy).
BOOLEAN_OPTIONS = ("sub_policy_per_team", "infer_policies")
#: The options the algorithm owns and passes on to its policy, which builds networks for them.
ALGORITHM_OWNED_POLICY_OPTIONS = ("n_sub_policies", "infer_policies")
#: The remaining-progress values at which a schedule is evaluated when it is given.
SCHEDULE_PROBES = tuple(np.linspace(1.0, 0.0, 21).tolist())


def _describe(value: Any) -> str:
    return f"{value!r} ({type(value).__name__})" if isinstance(value, bool) else repr(value)


class InvalidSetting(ValueError):
    """A setting the checks refuse; ``name`` is the argument (``policy_kwargs['net_arch']`` for a part of one)."""

    def __init__(self, message: str, name: str) -> None:
        super().__init__(message)
        self.name = name


def _fail(name: str, value: Any, expected: str) -> None:
    raise InvalidSetting(f"{name}={_describe(value)} is not valid: {expected}.", name)


def is_integer(value: Any) -> bool:
    # Integral types only (int, numpy integers): SB3 sizes arrays with these, and a float fails there.
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def check_integer(name: str, value: Any, minimum: int, expected: str) -> None:
    """``value`` must be an integer (an int or a numpy integer, not a bool) of at least ``minimum``."""
    if not is_integer(value) or value < minimum:
        _fail(name, value, expected)


def check_number(
    name: str,
    value: Any,
    expected: str,
    low: float = -math.inf,
    high: float = math.inf,
    low_open: bool = False,
) -> None:
    """``value`` must be a finite real number in ``[low, high]`` (``(low, high]`` when ``low_open``)."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > low if low_open else value >= low) and value <= high
    if not ok:
        _fail(name, value, expected)


def schedule_values(name: str, value: Any) -> list[float]:
    """Evaluate a float, string or callable schedule at :data:`SCHEDULE_PROBES`.

    :raises ValueError: when it cannot be read, raises, or returns something that is not a number
    """
    try:
        schedule = make_schedule(value)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name}={value!r} is not a schedule: {error}") from None
    values = []
    for progress in SCHEDULE_PROBES:
        try:
            values.append(float(schedule(progress)))
        except Exception as error:  # a user's callable: report whatever it raised, with where
            raise ValueError(
                f"{name}={value!r} fails at progress_remaining={progress:g}: {type(error).__name__}: {error}. "
                "A schedule takes the remaining progress (1 at the start, 0 at the end) and returns a number."
            ) from None
    return values


def check_boolean(name: str, value: Any) -> None:
    """``value`` must be ``True`` or ``False`` (a string such as ``"no"`` is truthy, so it is refused)."""
    if not isinstance(value, (bool, np.bool_)):
        _fail(name, value, "True or False")


def check_count(name: str, value: Any, minimum: int, expected: str) -> None:
    """A whole number of at least ``minimum``: an integer, or a float that is one (``2.0`` from a YAML file);
    ``inf``, NaN and ``1.5`` are refused."""
    whole = isinstance(value, float) and math.isfinite(value) and value.is_integer()
    if not (is_integer(value) or whole) or value < minimum:
        _fail(name, value, expected)


def check_learning_rate(value: Any) -> None:
    """A positive learning rate, or a schedule that is finite, never negative and positive at the start.

    Schedules reaching 0 at the end (rl-zoo3's ``lin_<start>``) are legal.
    """
    if isinstance(value, (bool, np.bool_)):
        _fail("learning_rate", value, "a number or a schedule, not a boolean; use e.g. 1e-3")
    values = schedule_values("learning_rate", value)
    bad = [(p, v) for p, v in zip(SCHEDULE_PROBES, values, strict=True) if not (math.isfinite(v) and v >= 0)]
    if bad or values[0] <= 0:
        where = f" (at progress_remaining={bad[0][0]:g} it gives {bad[0][1]!r})" if bad else ""
        _fail(
            "learning_rate",
            value,
            f"a learning rate must be > 0 at the start and finite and >= 0 throughout{where}; "
            "use e.g. 1e-3, 'lin_1e-3' (down to 0) or 'lin_1e-3_1e-4'",
        )


def check_temperature(value: Any) -> None:
    """The Gumbel-softmax temperature: finite and > 0 at every probed progress (0 divides the logits by 0)."""
    values = schedule_values("gumbel_temperature", value)
    bad = [(p, v) for p, v in zip(SCHEDULE_PROBES, values, strict=True) if not (math.isfinite(v) and v > 0)]
    if bad:
        progress, reached = bad[0]
        _fail(
            "gumbel_temperature",
            value,
            f"the temperature must stay finite and > 0, but at progress_remaining={progress:g} it is {reached!r}; "
            "use a float > 0, or a schedule with a positive end such as 'lin_1.0_0.1' or 'exp_1.0_0.1'",
        )


def check_net_arch(net_arch: Any) -> None:
    """``None``, a list of positive layer sizes, or ``dict(pi=[...], qf=[...])`` of such lists."""
    if net_arch is None:
        return
    expected = (
        "net_arch is a list of positive layer sizes (e.g. [64, 64]) or dict(pi=[...], qf=[...]); "
        "[] means no hidden layer"
    )
    if isinstance(net_arch, Mapping):
        if not set(net_arch) <= {"pi", "qf"}:
            _fail(
                "policy_kwargs['net_arch']",
                net_arch,
                f"{expected} (unknown keys {sorted(set(net_arch) - {'pi', 'qf'})})",
            )
        layers = [size for key in ("pi", "qf") for size in net_arch.get(key, [])]
    elif isinstance(net_arch, Sequence) and not isinstance(net_arch, str):
        layers = list(net_arch)
    else:
        _fail("policy_kwargs['net_arch']", net_arch, expected)
    if not all(is_integer(size) and size >= 1 for size in layers):
        _fail("policy_kwargs['net_arch']", net_arch, expected)


def check_train_freq(train_freq: Any) -> None:
    """An int >= 1, or ``(n >= 1, "step" | "episode")`` (also SB3's ``TrainFreq``)."""
    expected = "an integer >= 1 (env steps), or a tuple (n >= 1, 'step' or 'episode')"
    if isinstance(train_freq, TrainFreq):
        train_freq = (train_freq.frequency, train_freq.unit.value)
    if isinstance(train_freq, tuple):
        if len(train_freq) != 2 or str(getattr(train_freq[1], "value", train_freq[1])) not in ("step", "episode"):
            _fail("train_freq", train_freq, expected)
        frequency = train_freq[0]
    else:
        frequency = train_freq
    if not is_integer(frequency) or frequency < 1:
        _fail("train_freq", train_freq, expected)


def check_replay_buffer(
    replay_buffer_class: Any, replay_buffer_kwargs: Mapping[str, Any] | None, optimize_memory_usage: Any
) -> None:
    """A :class:`MultiAgentReplayBuffer` (subclass); the buffer itself refuses ``optimize_memory_usage``
    with time limits (see :class:`MultiAgentReplayBuffer`), when the model builds it."""
    if replay_buffer_class is not None and not (
        isinstance(replay_buffer_class, type) and issubclass(replay_buffer_class, MultiAgentReplayBuffer)
    ):
        _fail(
            "replay_buffer_class",
            replay_buffer_class,
            "the algorithms sample per-agent rewards and terminations: use None (the default) or a subclass of "
            "sb3_maddpg.common.buffers.MultiAgentReplayBuffer",
        )
    if replay_buffer_kwargs is not None and not isinstance(replay_buffer_kwargs, Mapping):
        _fail("replay_buffer_kwargs", replay_buffer_kwargs, "a dict of the replay buffer's keyword arguments, or None")
    if not isinstance(optimize_memory_usage, (bool, np.bool_)):
        _fail("optimize_memory_usage", optimize_memory_usage, "True or False")


def check_action_noise(action_noise: Any, gaussian_exploration: bool, action_space: spaces.Space) -> None:
    """An explicit SB3 action noise: only for ``tanh`` (Box, not simplex) actions, shaped like the joint action."""
    if action_noise is None:
        return
    if not isinstance(action_noise, ActionNoise):
        _fail("action_noise", action_noise, "an SB3 ActionNoise (e.g. NormalActionNoise) or None")
    if not gaussian_exploration:
        _fail(
            "action_noise",
            action_noise,
            "discrete and simplex actions (policy_kwargs=dict(simplex_actions=True)) explore by Gumbel sampling, "
            "and an action noise would be ignored or would leave the probability simplex: use action_noise=None",
        )
    # A model trained on n envs keeps SB3's per-env wrapper (VectorizedActionNoise): check the noise of one env.
    mean = getattr(getattr(action_noise, "base_noise", action_noise), "_mu", None)
    if mean is not None:
        try:
            fits = np.broadcast_shapes(np.shape(mean), action_space.shape) == action_space.shape
        except ValueError:
            fits = False
        if not fits:
            _fail(
                "action_noise",
                action_noise,
                f"its mean has shape {np.shape(mean)}, the joint action {action_space.shape}: build it with "
                f"np.zeros({action_space.shape})",
            )


def check_algorithm_arguments(arguments: Mapping[str, Any]) -> None:
    """Check MADDPG's (and IDDPG's) constructor arguments; the caller passes its ``locals()``.

    :raises ValueError: naming the first bad argument, its value, and what would work
    """
    a = arguments
    check_learning_rate(a["learning_rate"])
    check_integer("buffer_size", a["buffer_size"], 1, "the replay buffer holds at least 1 transition (e.g. 1_000_000)")
    check_integer("learning_starts", a["learning_starts"], 0, "an integer number of env steps >= 0")
    check_integer("batch_size", a["batch_size"], 1, "each update needs at least 1 transition (e.g. 256, 1024)")
    if a["batch_size"] > a["buffer_size"]:
        _fail(
            "batch_size",
            a["batch_size"],
            f"a batch holds at most buffer_size={a['buffer_size']} transitions (each update draws batch_size of "
            "them): lower batch_size or raise buffer_size",
        )
    check_number("tau", a["tau"], "the soft target update coefficient lies in (0, 1] (the paper: 0.01)", 0, 1, True)
    check_number("gamma", a["gamma"], "the discount factor lies in [0, 1] (the paper: 0.95)", 0, 1)
    check_train_freq(a["train_freq"])
    if not (is_integer(a["gradient_steps"]) and (a["gradient_steps"] >= 1 or a["gradient_steps"] == -1)):
        _fail("gradient_steps", a["gradient_steps"], "an integer >= 1, or -1 for as many as env steps collected")
    check_number("exploration_noise", a["exploration_noise"], "a noise std >= 0 (0: no noise)", 0)
    check_temperature(a["gumbel_temperature"])
    if a["max_grad_norm"] is not None:
        check_number(
            "max_grad_norm",
            a["max_grad_norm"],
            "the gradient-norm clip must be > 0 (<= 0 stops or reverses learning); use None for no clipping",
            0,
            low_open=True,
        )
    check_number("actor_reg", a["actor_reg"], "the weight of the actors' L2 output penalty is >= 0 (0: none)", 0)
    check_replay_buffer(a["replay_buffer_class"], a["replay_buffer_kwargs"], a["optimize_memory_usage"])
    policy_kwargs = a["policy_kwargs"]
    if policy_kwargs is not None and not isinstance(policy_kwargs, Mapping):
        _fail("policy_kwargs", policy_kwargs, "a dict of the policy's keyword arguments, or None")
    check_net_arch((policy_kwargs or {}).get("net_arch"))
    check_integer("stats_window_size", a["stats_window_size"], 1, "at least 1 episode")
    # Their signs are checked by the algorithm itself; NaN passes a sign check, so finiteness here.
    check_number("target_policy_noise", a["target_policy_noise"], "a finite noise std >= 0 (0: none, the paper)")
    check_number("target_noise_clip", a["target_noise_clip"], "a finite bound >= 0")
    check_number("inference_entropy_weight", a["inference_entropy_weight"], "a weight >= 0", 0)
    check_algorithm_options(a)


def check_algorithm_options(arguments: Mapping[str, Any]) -> None:
    """Check the options MADDPG adds to SB3's: the estimator, the noise type, ensembles, inferred policies
    (which ``policy_kwargs`` may repeat, as a saved model's do, but not contradict) and TD3's options.

    :raises ValueError: naming the bad option, its value, and what would work
    """
    a = arguments
    try:
        check_estimator(a["gumbel_estimator"], a["gumbel_estimator_kwargs"])
    except ValueError as error:
        raise ValueError(f"gumbel_estimator / gumbel_estimator_kwargs: {error}") from None
    if a["noise_type"] not in NOISE_TYPES:
        raise ValueError(f"noise_type must be one of {NOISE_TYPES}, got {a['noise_type']!r}.")
    check_count("n_sub_policies", a["n_sub_policies"], 1, "a positive integer (1: no ensemble)")
    check_count("policy_delay", a["policy_delay"], 1, "a positive integer (1: no delay)")
    for name in BOOLEAN_OPTIONS:
        check_boolean(name, a[name])
    for name in ALGORITHM_OWNED_POLICY_OPTIONS:
        if name in (a["policy_kwargs"] or {}) and a["policy_kwargs"][name] != a[name]:
            algorithm = type(a["self"]).__name__ if "self" in a else "MADDPG"
            raise InvalidSetting(
                f"policy_kwargs[{name!r}]={a['policy_kwargs'][name]!r} differs from the algorithm's {name}="
                f"{a[name]!r}: set it on the algorithm, e.g. {algorithm}(..., {name}=...).",
                f"policy_kwargs[{name!r}]",
            )
    if a["target_policy_noise"] < 0 or a["target_noise_clip"] < 0:
        raise ValueError(
            f"target_policy_noise and target_noise_clip must be >= 0, got {a['target_policy_noise']!r} and "
            f"{a['target_noise_clip']!r}."
        )


def check_learn_arguments(total_timesteps: Any, log_interval: Any) -> None:
    """Check ``learn``'s ``total_timesteps`` and ``log_interval``."""
    check_integer("total_timesteps", total_timesteps, 0, "an integer number of env steps >= 0")
    if log_interval is not None:
        check_integer("log_interval", log_interval, 1, "log every log_interval >= 1 episodes, or None for never")


#: Arguments of the constructor that are not settings of the model's training (``load`` takes them apart).
NOT_SETTINGS = ("self", "policy", "env", "device", "seed", "verbose", "tensorboard_log", "_init_setup_model")


def constructor_settings(algorithm: type, values: Mapping[str, Any]) -> dict[str, Any]:
    """The constructor arguments a model's attributes (a loaded file's ``data``, ``load``'s keyword
    arguments) stand for, with the constructor's defaults for those they lack.

    :param algorithm: the class (MADDPG, IDDPG, MATD3 or a subclass)
    :param values: attribute names to values (SB3 keeps ``stats_window_size`` as ``_stats_window_size``)
    """
    import inspect

    for cls in algorithm.__mro__:  # the first __init__ that names them all (not a subclass's that passes them on)
        parameters = inspect.signature(cls.__init__).parameters
        if "buffer_size" in parameters:
            break
    settings = {}
    for name, parameter in parameters.items():
        if name in NOT_SETTINGS or parameter.kind in (parameter.VAR_POSITIONAL, parameter.VAR_KEYWORD):
            continue
        settings[name] = values.get(name, values.get(f"_{name}", parameter.default))
    return settings


def check_loaded_settings(
    algorithm: type, data: Mapping[str, Any], overrides: Mapping[str, Any], source: str, loader: str
) -> None:
    """The constructor's checks on what ``load`` puts into a model: the file's values, then with
    ``load``'s keyword arguments over them (SB3's ``load`` sets both without a check).

    :param algorithm: the loading class
    :param data: the file's entries
    :param overrides: ``load``'s keyword arguments (rl-zoo3's ``-params`` with ``-i``)
    :param source: the file, for messages
    :param loader: the loading call, for messages
    :raises ValueError: with the constructor's message (prefixed by the file when the file holds the value)
    """
    settings = constructor_settings(algorithm, {**data, **overrides})
    sizes = settings["batch_size"], settings["buffer_size"]
    if "buffer_size" in overrides and "batch_size" not in overrides and all(is_integer(size) for size in sizes):
        # A smaller buffer for a model that only plays (rl-zoo3's enjoy loads with buffer_size=1) is fine.
        settings["buffer_size"] = max(sizes)
    try:
        check_algorithm_arguments(settings)
    except ValueError as error:
        name = getattr(error, "name", "").split("[")[0]
        if name in overrides or not name:
            check_algorithm_arguments(constructor_settings(algorithm, overrides))  # the caller's own value is bad
            if name:
                raise
        raise ValueError(
            f"{source} holds a setting that the constructor refuses: {error} Pass a good value to "
            f"{loader}(..., name=value), or retrain."
        ) from None


def check_buffer_spaces(
    observation_space: spaces.Space, action_space: spaces.Space, replay_buffer_kwargs: Mapping[str, Any], n_agents: int
) -> None:
    """Refuse, when the model is built, spaces and buffer options the replay buffer cannot store or the update
    cannot read (they used to fail at the first update, after ``learning_starts``)."""
    given = replay_buffer_kwargs.get("n_agents")
    if given is not None and given != n_agents:
        _fail("replay_buffer_kwargs['n_agents']", given, f"the env has {n_agents} agents: leave it out")
    if isinstance(observation_space, spaces.Box) and not np.issubdtype(observation_space.dtype, np.floating):
        _fail(
            "observation_space",
            observation_space,
            "the joint observations are floats (JointEnv makes them float32); convert the env's observations, e.g. "
            "with gymnasium.wrappers.DtypeObservation(env, np.float32)",
        )
    if isinstance(action_space, spaces.Box):
        if not np.issubdtype(action_space.dtype, np.floating):
            _fail("action_space", action_space, "continuous actions are floats; use MultiDiscrete for integer actions")
        if 0 in action_space.shape:
            _fail("action_space", action_space, "every agent needs at least one action value")
