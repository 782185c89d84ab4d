"""Shared machinery of the batched MPE scenarios: ``n_envs`` worlds of one scenario stepped together.

A scenario subclass of :class:`MPEBatch` names its single env (the ``raw_env`` of its
``simple_<name>_v0`` module, over mpe2) and fills in how a start state is drawn, what each
agent observes, the rewards and the metrics, all on arrays with the worlds along the first
axis. The single env is kept as the reference: the batch takes from it the spaces, the agent
spec (through :class:`~sb3_maddpg.envs.joint_env.JointEnv`) and the entities' properties, it
checks the keywords, and it draws world ``i`` for :meth:`MPEBatch.render`.

Start states come from one generator per world, seeded as mpe2 seeds its env, and drawn
in mpe2's order (the goal indices, then every entity's position), so world ``i`` after
``reset(seeds=[..., s, ...])`` is the single env after ``reset(seed=s)``, and goes on as it
does through the following resets.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, ClassVar

import numpy as np
from gymnasium.utils import seeding

from sb3_maddpg.envs.joint_env import JointEnv
from sb3_maddpg.envs.particle.actions import MOVE_DIM, MOVES
from sb3_maddpg.envs.particle.batch import BatchedParticleWorld, sensitivities

from ._base import MetricTracker


class UnsupportedOption(ValueError):
    """An env keyword the batched form does not implement (``make_vec_env`` then uses single envs)."""


class BatchMetricTracker:
    """:class:`~sb3_maddpg.envs.mpe._base.MetricTracker`'s episode aggregates, for every world at once.

    :param single: the single env's tracker class, whose ``totals``, ``means`` and ``maxima`` it keeps
    :param n_envs: number of worlds
    """

    def __init__(self, single: type[MetricTracker], n_envs: int) -> None:
        self.totals, self.means, self.maxima = dict(single.totals), dict(single.means), dict(single.maxima)
        self._steps = np.zeros(n_envs, dtype=np.int64)
        self._sums = {key: np.zeros(n_envs) for key in {**self.totals, **self.means}}
        self._max = {key: np.full(n_envs, -math.inf) for key in self.maxima}
        self.report: dict[str, np.ndarray] = {}

    def reset(self, worlds: slice | np.ndarray, values: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Start new episodes in ``worlds``; ``values`` are the current states' metrics of every world."""
        self._steps[worlds] = 0
        for sums in self._sums.values():
            sums[worlds] = 0.0
        for maxima in self._max.values():
            maxima[worlds] = -math.inf
        return self._report(values)

    def update(self, values: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Count the states after a step of every world; return the episodes' metrics so far."""
        self._steps += 1
        for key, sums in self._sums.items():
            sums += values[key]
        for key, maxima in self._max.items():
            np.maximum(maxima, values[key], out=maxima)
        return self._report(values)

    def _report(self, values: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        report = dict(values)
        started = self._steps > 0
        for key, name in self.totals.items():
            report[name] = self._sums[key].copy()
        for key, name in self.means.items():
            report[name] = np.where(started, self._sums[key] / np.maximum(self._steps, 1), report[key])
        for key, name in self.maxima.items():
            report[name] = np.where(started, self._max[key], report[key])
        self.report = report
        return report


class _ReplayDraws:
    """Stands in for a generator in mpe2's ``reset_world``: the stored goal indices, then zeros."""

    def __init__(self, integers: Sequence[int]) -> None:
        self._integers = list(integers)

    def integers(self, *args: Any, **kwargs: Any) -> int:
        return self._integers.pop(0)

    def uniform(self, low: float, high: float, size: Any = None) -> np.ndarray:
        return np.zeros(size)


class MPEBatch:
    """``n_envs`` worlds of one MPE scenario with joint arrays: observations ``(n_envs, n_agents, obs_dim)``
    float32, actions ``(n_envs, n_agents, act_dim)`` (``(n_envs, n_agents)`` integers when discrete),
    rewards ``(n_envs, n_agents)``.

    Worlds are not reset automatically: :meth:`step` reports the truncations (and terminations)
    and the caller resets the worlds it wants (:class:`~sb3_maddpg.common.vec_env.BatchedVecEnv`
    does). Keywords are the single env's; those it does not implement raise :class:`UnsupportedOption`.

    :param n_envs: number of worlds
    :param max_cycles: steps per episode (25 in the paper)
    :param continuous_actions: ``Box(0, 1)`` actions if ``True`` (default), else ``Discrete``
    :param render_mode: ``None`` or ``"rgb_array"``
    :param env_kwargs: the scenario's own keywords (as its single env)
    """

    #: the scenario's single env (``raw_env`` of its ``simple_<name>_v0`` module)
    single_env_class: ClassVar[type]
    #: the single env's metric tracker, whose metric names the batch keeps
    tracker_class: ClassVar[type[MetricTracker]]
    #: keyword -> the only value the batch implements (others raise UnsupportedOption)
    fixed_options: ClassVar[Mapping[str, Any]] = {"benchmark_data": False}
    #: number of choices of each goal index mpe2's ``reset_world`` draws, in its order
    goal_draws: ClassVar[tuple[int, ...]] = ()

    def __init__(
        self,
        n_envs: int = 1,
        max_cycles: int = 25,
        continuous_actions: bool = True,
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        if int(n_envs) != n_envs or n_envs < 1:
            raise ValueError(f"n_envs must be a positive integer, got {n_envs!r}.")
        self.check_options(env_kwargs)
        self.n_envs = int(n_envs)
        self.reference_kwargs = dict(env_kwargs)
        self.reference = self.single_env_class(
            max_cycles=max_cycles, continuous_actions=continuous_actions, render_mode=render_mode, **env_kwargs
        )
        joint = JointEnv(self.reference)
        self.agent_spec = joint.agent_spec
        self.observation_space, self.action_space = joint.observation_space, joint.action_space
        self.possible_agents = list(self.reference.possible_agents)
        self.metadata, self.render_mode = dict(self.reference.metadata), render_mode
        self.max_cycles, self.continuous_actions = int(max_cycles), bool(continuous_actions)
        mpe_world = self.reference.world
        self.world = BatchedParticleWorld.from_mpe(mpe_world, self.n_envs)
        self.n_agents = self.world.n_agents
        self._setup_actions(mpe_world)
        self._setup_starts(mpe_world)
        #: For each agent the other agents, ascending: ``(n_agents, n_agents - 1)`` (mpe2's ``others`` lists).
        n = self.n_agents
        self._others = np.array([[j for j in range(n) if j != i] for i in range(n)], dtype=np.intp).reshape(n, n - 1)
        self.setup(mpe_world)
        self._generators = [seeding.np_random(None)[0] for _ in range(self.n_envs)]
        self.goals = np.zeros((self.n_envs, len(self.goal_draws)), dtype=np.int64)
        self._start_pos = np.zeros_like(self.world.pos)
        self._steps = np.zeros(self.n_envs, dtype=np.int64)
        self._no_terminations = np.zeros((self.n_envs, self.n_agents), dtype=bool)
        self._obs = np.zeros((self.n_envs, *self.observation_space.shape), dtype=np.float32)
        self.tracker = BatchMetricTracker(self.tracker_class, self.n_envs)
        self._cache: dict[str, Any] = {}

    @classmethod
    def check_options(cls, env_kwargs: Mapping[str, Any]) -> None:
        """Raise :class:`UnsupportedOption` for a keyword value the batched form does not implement."""
        for key, value in env_kwargs.items():
            if key in cls.fixed_options and value != cls.fixed_options[key]:
                raise UnsupportedOption(
                    f"The batched {cls.__name__} does not implement {key}={value!r} (only {cls.fixed_options[key]!r}): "
                    "use the single env (gymnasium.make, or SB3's make_vec_env)."
                )

    # -- scenario hooks -------------------------------------------------------------------
    def setup(self, mpe_world: Any) -> None:
        """Keep the scenario's constant arrays (index sets, colours)."""

    def place_goals(self, worlds: np.ndarray) -> None:
        """Set what depends on the goal indices just drawn into ``self.goals[worlds]``."""

    def observe(self) -> np.ndarray:
        """Every world's observations, ``(n_envs, n_agents, obs_dim)`` float32 (zero-padded)."""
        raise NotImplementedError

    def rewards(self) -> np.ndarray:
        """Every agent's reward in every world after a step, ``(n_envs, n_agents)`` float64."""
        raise NotImplementedError

    def measure(self) -> dict[str, np.ndarray]:
        """The current state's metrics of every world, ``(n_envs,)`` each."""
        raise NotImplementedError

    def is_terminal(self) -> np.ndarray | None:
        """Which worlds end early on success, ``(n_envs,)`` bool (mpe2's ``is_terminal``); ``None``: none can."""
        return None

    # -- geometry helpers -------------------------------------------------------------------
    @staticmethod
    def distances(delta: np.ndarray) -> np.ndarray:
        """``sqrt(dx**2 + dy**2)`` of complex ``dx + i dy`` (or over a last axis of 2), as mpe2 computes it."""
        if np.iscomplexobj(delta):
            return np.sqrt(np.square(delta.real) + np.square(delta.imag))
        return np.sqrt(np.square(delta[..., 0]) + np.square(delta[..., 1]))

    def relative(self, entities: np.ndarray | slice, observers: np.ndarray | slice) -> np.ndarray:
        """``p_entity - p_observer`` as complex numbers, ``(n_envs, n_observers, n_entities)``."""
        z = self.world.zpos
        return z[:, None, entities] - z[:, observers, None]

    def others_relative(self) -> np.ndarray:
        """``p_other - p_agent`` for each agent's other agents in ascending order, complex ``(n_envs, n, n - 1)``."""
        z = self.world.zpos[:, : self.n_agents]
        return np.take(z, self._others, axis=1) - z[:, :, None]

    def cached(self, key: str, compute: Any) -> Any:
        """``compute()``, once per state: the geometry that observations, rewards and metrics share."""
        if key not in self._cache:
            self._cache[key] = compute()
        return self._cache[key]

    # -- start states ---------------------------------------------------------------------
    def _setup_starts(self, mpe_world: Any) -> None:
        """Each entity's start box: mpe2 draws ``uniform(low, high, 2)`` per agent, then per landmark."""
        low = np.full(self.world.n_entities, -1.0)
        high = np.full(self.world.n_entities, 1.0)
        self.start_box(low, high)
        self._start_low, self._start_range = low[:, None], (high - low)[:, None]

    def start_box(self, low: np.ndarray, high: np.ndarray) -> None:
        """Change the entities' start boxes in place (default ``[-1, 1]`` for all)."""

    def reset(
        self,
        seeds: Sequence[int | None] | None = None,
        options: Sequence[dict[str, Any] | None] | None = None,
        worlds: np.ndarray | None = None,
    ) -> np.ndarray:
        """Start a new episode in every world, or where the boolean mask ``worlds`` holds.

        :param seeds: one seed (or ``None``: go on with the world's generator) per world
        :param options: accepted for the protocol; mpe2's reset ignores them
        :param worlds: ``(n_envs,)`` bool mask of the worlds to reset (default: all)
        :return: the observations of every world, ``(n_envs, n_agents, obs_dim)`` float32
        """
        indices = np.arange(self.n_envs) if worlds is None else np.flatnonzero(worlds)
        if seeds is not None:
            if len(seeds) != self.n_envs:
                raise ValueError(f"Expected one seed per world ({self.n_envs}), got {len(seeds)}.")
            for i in indices:
                if seeds[i] is not None:
                    self._generators[i] = seeding.np_random(int(seeds[i]))[0]
        # mpe2's draws, world by world (each world has its own stream): goal indices, then positions.
        n_doubles = 2 * self.world.n_entities
        draws = np.empty((len(indices), n_doubles))
        for row, i in enumerate(indices):
            generator = self._generators[i]
            for g, choices in enumerate(self.goal_draws):
                self.goals[i, g] = generator.integers(choices)
            draws[row] = generator.random(n_doubles)
        # uniform(low, high) is low + (high - low) * random(), in numpy as here.
        pos = self._start_low + self._start_range * draws.reshape(len(indices), -1, 2)
        self.world.reset_state(indices, pos)
        self._cache.clear()
        self._start_pos[indices] = pos
        self._steps[indices] = 0
        self.place_goals(indices)
        self.tracker.reset(indices, self.measure())
        return self.observe()

    # -- actions --------------------------------------------------------------------------
    def _setup_actions(self, mpe_world: Any) -> None:
        world = self.world
        self._sensitivity = sensitivities(mpe_world)[:, None]
        self._agent_movable = world.movable[: self.n_agents]
        self._all_agents_move = bool(self._agent_movable.all())
        self._act_dims = np.array(self.agent_spec.act_dims)
        agents = np.arange(self.n_agents)
        if not self.agent_spec.discrete:
            low, high = self.action_space.low, self.action_space.high
            self._act_low, self._act_high = low, high
            self._real_dims = np.arange(low.shape[1])[None, :] < self._act_dims[:, None]
            if world.dim_c:
                offset = np.where(self._agent_movable, MOVE_DIM, 0)[:, None] + np.arange(world.dim_c)
                self._comm_index = (agents[:, None], np.minimum(offset, low.shape[1] - 1))

    def _check_actions(self, actions: Any) -> np.ndarray:
        actions = np.asarray(actions)
        expected = (self.n_envs, *self.action_space.shape)
        if actions.shape != expected:
            raise ValueError(
                f"Expected actions of shape {expected} (n_envs, n_agents{', act_dim' if len(expected) == 3 else ''}), "
                f"got {actions.shape}."
            )
        if self.agent_spec.discrete:
            if not np.issubdtype(actions.dtype, np.integer):
                if not np.isfinite(actions).all() or np.any(actions != np.round(actions)):
                    self._raise_bad(~np.isfinite(actions) | (actions != np.round(actions)), "is not an integer")
                actions = actions.astype(np.int64)
            bad = (actions < 0) | (actions >= self._act_dims)
            if bad.any():
                self._raise_bad(bad, f"is out of range (agents' action counts {self._act_dims.tolist()})")
            return actions
        # One reduction: a NaN or inf anywhere makes the sum non-finite (then find the agent).
        if not math.isfinite(actions.sum()) and not np.isfinite(actions).all():
            self._raise_bad(~np.isfinite(actions).all(axis=2), "is NaN or inf: actions must be finite")
        # np.clip's bounds, without its Python wrapper (a few microseconds a step).
        return np.minimum(np.maximum(actions, self._act_low), self._act_high).astype(np.float32, copy=False)

    def _raise_bad(self, bad: np.ndarray, problem: str) -> None:
        world, agent = (int(i) for i in np.argwhere(bad)[0][:2])
        raise ValueError(
            f"The action of agent {self.possible_agents[agent]!r} in world {world} {problem}; "
            "no world was stepped. Fix the actions and step again."
        )

    def decode(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """mpe2's ``_set_action`` for every agent of every world: forces ``(n_envs, n_agents, 2)``, messages."""
        world = self.world
        moving = self._agent_movable[:, None]
        if self.agent_spec.discrete:
            move = actions % MOVE_DIM
            u = np.where(moving, MOVES[move] * self._sensitivity, 0.0)
            if not world.dim_c:
                return u, None
            symbol = np.where(self._agent_movable, actions // MOVE_DIM, actions)
            return u, np.eye(world.dim_c)[np.minimum(symbol, world.dim_c - 1)]
        if self._agent_movable.any():
            # mpe2 subtracts in the actions' float32, then widens.
            u = (actions[..., 2:5:2] - actions[..., 1:4:2]).astype(np.float64) * self._sensitivity
            if not self._all_agents_move:
                u = np.where(moving, u, 0.0)
        else:
            u = np.zeros((self.n_envs, self.n_agents, world.dim_p))
        if not world.dim_c:
            return u, None
        return u, actions[:, self._comm_index[0], self._comm_index[1]].astype(np.float64)

    # -- stepping -------------------------------------------------------------------------
    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Step every world once.

        :param actions: ``(n_envs, n_agents, act_dim)`` in ``[0, 1]`` (clipped; padded dims ignored),
            or ``(n_envs, n_agents)`` integers with discrete actions
        :return: observations ``(n_envs, n_agents, obs_dim)`` float32; rewards ``(n_envs, n_agents)``;
            terminations and truncations ``(n_envs, n_agents)`` bool; the metrics, ``(n_envs,)`` each
        """
        actions = self._check_actions(actions)
        u, c = self.decode(actions)
        self.world.step(u, c)
        self._cache.clear()
        self._steps += 1
        rewards = self.rewards()
        truncated = self._steps >= self.max_cycles
        truncations = np.repeat(truncated[:, None], self.n_agents, axis=1)
        terminal = self.is_terminal()
        if terminal is not None and (terminal := terminal & ~truncated).any():
            terminations = np.repeat(terminal[:, None], self.n_agents, axis=1)
        else:
            terminations = self._no_terminations.copy()
        metrics = self.tracker.update(self.measure())
        return self.observe(), rewards, terminations, truncations, metrics

    def metrics(self) -> dict[str, np.ndarray]:
        """The task metrics of every world so far, ``(n_envs,)`` each (as in the single env's ``info["metrics"]``)."""
        return self.tracker.report

    def _padded(self, parts: Sequence[tuple[np.ndarray | slice, Sequence[np.ndarray]]]) -> np.ndarray:
        """Write each role's observation parts (``(n_envs, n_role, k)`` float64) into the padded joint array."""
        if len(parts) == 1 and isinstance(parts[0][0], slice) and parts[0][0] == slice(None):
            block = np.concatenate(parts[0][1], axis=-1, dtype=np.float32)
            if block.shape == self._obs.shape:  # every agent sees as much: no padding to write
                return block
        obs = self._obs.copy()
        for agents, pieces in parts:
            block = np.concatenate(pieces, axis=-1, dtype=np.float32)
            obs[:, agents, : block.shape[-1]] = block
        return obs

    # -- single envs ----------------------------------------------------------------------
    def load_into(self, env: Any, index: int) -> Any:
        """Put world ``index``'s state (positions, velocities, messages, goals, colours) into a single env."""
        if not env.agents:
            env.reset()  # mpe2's wrappers render or step nothing before a first reset
        mpe2_env = env._mpe2
        mpe2_env.scenario.reset_world(mpe2_env.world, _ReplayDraws(self.goals[index].tolist()))
        entities = mpe2_env.world.entities
        for e, entity in enumerate(entities):
            entity.state.p_pos = self.world.pos[index, e].copy()
            entity.state.p_vel = self.world.vel[index, e].copy()
        for a, agent in enumerate(mpe2_env.world.agents):
            agent.state.c = self.world.comm[index, a].copy()
        mpe2_env.original_cam_range = np.max(np.abs(self._start_pos[index]))
        return env

    @property
    def worlds(self) -> Sequence[Any]:
        """``worlds[i]``: the single env, loaded with world ``i``'s state when read (one env for all worlds:
        a thousand worlds make no thousand mpe2 envs; what is set on it is set for every world)."""
        return _WorldEnvs(self)

    def render(self, index: int = 0) -> np.ndarray | None:
        """Render world ``index`` as its single env would (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        return self.load_into(self.reference, index).render()

    def close(self) -> None:
        self.reference.close()


class _WorldEnvs(Sequence):
    """``batch.worlds[i]``: the reference single env holding world ``i``'s state (``get_attr``, ``env_method``)."""

    def __init__(self, batch: MPEBatch) -> None:
        self._batch = batch

    def __len__(self) -> int:
        return self._batch.n_envs

    def __getitem__(self, index: int) -> Any:  # type: ignore[override]
        batch = self._batch
        if not 0 <= index < batch.n_envs:
            raise IndexError(f"world {index} out of range ({batch.n_envs} worlds)")
        return batch.load_into(batch.reference, index)
