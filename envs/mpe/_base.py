"""Shared machinery of the MPE scenarios: a thin ``ParallelEnv`` over an mpe2 env that adds metrics.

The wrapper changes no observation, reward or space of mpe2 (MIT, Farama Foundation): it
builds the mpe2 scenario with the MADDPG paper's defaults (25-step episodes, continuous
actions), clips continuous actions into their box before stepping (mpe2 would clip too, but
with one warning per action), and after every reset and step writes the scenario's metrics
into each agent's ``infos[agent]["metrics"]``.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.env import ParallelEnv

from sb3_maddpg.envs.checks import check_finite_actions, integer_option

from ..rendering import RENDER_MODES, human_window

#: The most agents, landmarks or obstacles an option may ask for: a step's collision and observation
#: work grows with the square of the entities (SimpleSpread with N=1000 took 22 s a step).
MAX_ENTITIES = 100


def count_option(name: str, value: Any, minimum: int = 1) -> int:
    """A count of agents, landmarks or obstacles: a whole number in ``[minimum, MAX_ENTITIES]``.

    :raises ValueError: for a non-integer (``inf``, ``2.7``) or a count out of range
    """
    count = integer_option(name, value, minimum)
    if count > MAX_ENTITIES:
        raise ValueError(
            f"{name}={count} is above the limit of {MAX_ENTITIES} entities per kind (a step's work grows with their "
            "square; sb3_maddpg.envs.mpe._base.MAX_ENTITIES)."
        )
    return count


def positions(entities: Sequence[Any]) -> np.ndarray:
    """The centres ``(n, 2)`` (float64) of mpe2 entities (agents or landmarks)."""
    return np.array([entity.state.p_pos for entity in entities], dtype=np.float64).reshape(len(entities), -1)


def sizes(entities: Sequence[Any]) -> np.ndarray:
    """The radii ``(n,)`` of mpe2 entities."""
    return np.array([entity.size for entity in entities], dtype=np.float64)


class MetricTracker(ABC):
    """Turns the world state into the episode's metrics.

    A subclass measures the values of one state in :meth:`measure`; the tracker adds the
    episode aggregates: for each ``step_name -> episode_name`` in :attr:`totals`, the sum of
    ``step_name`` over the steps so far, in :attr:`means`, its mean, and in :attr:`maxima`,
    its maximum. Rewards are computed on the state after each step, so the aggregates run over
    those states (the initial state is not counted). At reset no step has run: totals are 0,
    and means and maxima show the initial state's value.
    """

    #: step value -> name of its running sum over the episode
    totals: ClassVar[Mapping[str, str]] = {}
    #: step value -> name of its running mean over the episode
    means: ClassVar[Mapping[str, str]] = {}
    #: step value -> name of its running maximum over the episode
    maxima: ClassVar[Mapping[str, str]] = {}

    def __init__(self) -> None:
        self._steps = 0
        self._sums: dict[str, float] = {}
        self._maxima: dict[str, float] = {}

    @abstractmethod
    def measure(self, world: Any) -> dict[str, float]:
        """The metrics of one world state (pure: no episode bookkeeping)."""

    def reset(self, world: Any) -> dict[str, float]:
        """Start a new episode; return the metrics of the initial state."""
        self._steps = 0
        self._sums = dict.fromkeys({**self.totals, **self.means}, 0.0)
        self._maxima = dict.fromkeys(self.maxima, -math.inf)
        return self._report(self.measure(world))

    def update(self, world: Any) -> dict[str, float]:
        """Count the state after a step; return the metrics of the episode so far."""
        values = self.measure(world)
        self._steps += 1
        for key in self._sums:
            self._sums[key] += float(values[key])
        for key in self._maxima:
            self._maxima[key] = max(self._maxima[key], float(values[key]))
        return self._report(values)

    def _report(self, values: Mapping[str, float]) -> dict[str, float]:
        report = {key: float(value) for key, value in values.items()}
        for key, name in self.totals.items():
            report[name] = self._sums[key]
        for key, name in self.means.items():
            report[name] = self._sums[key] / self._steps if self._steps else report[key]
        for key, name in self.maxima.items():
            report[name] = self._maxima[key] if self._steps else report[key]
        return report


class MPEMetricsEnv(ParallelEnv):
    """An mpe2 scenario as a ``ParallelEnv``, unchanged but for the metrics in ``infos``.

    ``state()`` is mpe2's: every agent's observation, concatenated. It is offered as a method
    but not as ``state_space``, so the joint adapter does not announce a global state: it would
    repeat the joint observation (the paper's critic input ``x``) and double the replay buffer.

    A scenario subclass names its mpe2 factory, metric tracker and name as class attributes
    (:attr:`mpe2_parallel_env`, :attr:`tracker_class`, :attr:`env_name`) and adds keywords of
    its own only where it checks them.

    :param max_cycles: steps per episode; every agent is truncated together after them
    :param continuous_actions: ``Box(0, 1, (n,))`` actions if ``True``, else ``Discrete(n)``
    :param render_mode: ``None``, ``"rgb_array"`` (a headless 700x700 RGB frame) or ``"human"`` (that
        frame in a window, after each reset and step: :class:`~sb3_maddpg.envs.rendering.HumanWindow`)
    :param mpe2_kwargs: every other keyword of the mpe2 scenario, passed through
    """

    #: the mpe2 scenario's ``parallel_env`` factory
    mpe2_parallel_env: ClassVar[Callable[..., ParallelEnv]]
    #: the scenario's metrics
    tracker_class: ClassVar[type[MetricTracker]]
    #: this env's name (``metadata["name"]``)
    env_name: ClassVar[str]
    #: the metric whose last value is the episode's success (``info["is_success"]`` of the joint
    #: env), where the paper defines one; ``None`` where it reports no success
    success_metric: ClassVar[str | None] = None

    def __init__(
        self,
        max_cycles: int = 25,
        continuous_actions: bool = True,
        render_mode: str | None = None,
        **mpe2_kwargs: Any,
    ) -> None:
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}.")
        if int(max_cycles) != max_cycles or max_cycles < 1:
            raise ValueError(f"max_cycles must be a positive integer (the paper uses 25), got {max_cycles!r}.")
        self._env = type(self).mpe2_parallel_env(
            max_cycles=int(max_cycles),
            continuous_actions=bool(continuous_actions),
            # mpe2's own human mode redraws once per agent and step: it draws frames, our window shows them.
            render_mode="rgb_array" if render_mode == "human" else render_mode,
            **mpe2_kwargs,
        )
        # The mpe2 AEC env under the parallel and order-enforcing wrappers: it owns the world.
        self._mpe2 = self._env.unwrapped
        self.tracker = self.tracker_class()
        self.max_cycles = int(max_cycles)
        self.continuous_actions = bool(continuous_actions)
        self.render_mode = render_mode
        # Our own dict: mpe2 writes its name into a class-level dict shared by all its scenarios.
        self.metadata = {
            "name": self.env_name,
            "render_modes": list(RENDER_MODES),
            "render_fps": self._mpe2.metadata.get("render_fps", 10),
            "is_parallelizable": True,
        }
        self.possible_agents = list(self._env.possible_agents)
        self.agents: list[str] = []
        self.observation_spaces = {agent: self._env.observation_space(agent) for agent in self.possible_agents}
        self.action_spaces = {agent: self._env.action_space(agent) for agent in self.possible_agents}
        self.metrics: dict[str, float] = {}
        self._window = human_window(render_mode, self.env_name, self.metadata["render_fps"])

    @property
    def world(self) -> Any:
        """The mpe2 ``World`` (positions, velocities, messages, goals)."""
        return self._mpe2.world

    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def state(self) -> np.ndarray:
        """mpe2's global state: every agent's observation, concatenated (float32)."""
        return self._mpe2.state()

    def reset(self, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, infos = self._env.reset(seed=seed, options=options)
        self.agents = list(self._env.agents)
        self.metrics = self.tracker.reset(self.world)
        if self._window is not None:
            self._window.show_new(self._env.render)
        return obs, self._with_metrics(infos, obs.keys())

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("The episode is over (or was never started): call reset() before step().")
        if set(actions) != set(self.agents):
            missing, extra = sorted(set(self.agents) - set(actions)), sorted(set(actions) - set(self.agents))
            raise ValueError(
                f"step() needs exactly one action per live agent {self.agents}: missing {missing}, unexpected {extra}."
            )
        check_finite_actions(actions, self.agents)  # before mpe2 moves: a NaN would stay in the world's state
        if self.continuous_actions:
            actions = {agent: self._clip(agent, action) for agent, action in actions.items()}
        obs, rewards, terminations, truncations, infos = self._env.step(actions)
        self.agents = list(self._env.agents)
        self.metrics = self.tracker.update(self.world)
        if self._window is not None:
            self._window.show_new(self._env.render)
        return obs, rewards, terminations, truncations, self._with_metrics(infos, rewards.keys())

    def _clip(self, agent: str, action: Any) -> np.ndarray:
        space = self.action_spaces[agent]
        return np.clip(np.asarray(action, dtype=space.dtype), space.low, space.high)

    def _with_metrics(self, infos: Mapping[str, dict], agents: Any) -> dict[str, dict]:
        return {agent: {**infos.get(agent, {}), "metrics": dict(self.metrics)} for agent in agents}

    def render(self) -> np.ndarray | None:
        if self._window is not None:
            self._window.show(self._env.render)
            return None
        return self._env.render()

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
        self._env.close()
