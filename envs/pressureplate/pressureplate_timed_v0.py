"""The PressurePlate report's timed variant as a PettingZoo ``ParallelEnv``.

From "Analysis of Collaborative Learning Through Different MARL Algorithms in PressurePlate"
(a course report), built on the upstream rules (uoe-agents/pressureplate, MIT, Trevor McInroe 2021):

- a plate keeps its door open for an agent-specific number of steps after the agent steps off
  it: agents 0 and 1 use plate 1 for 5 and 12 steps, agents 2 and 3 plate 2 for 17 and 5 steps
  (the door stays open after the steps ``t .. t + hold - 1`` when the agent steps off at ``t``, so
  the agent gets ``hold`` more moves through it);
- the episode succeeds, and ends, when all agents stand in the goal zone;
- the default map is 28 rows by 14 columns with two plate/door pairs between three zones
  (:data:`~sb3_maddpg.envs.pressureplate.layouts.TIMED_MAP`), designed so that only the
  long-holding agent of each pair can get through its own door in time;
- each agent observes one layer of cell codes (``m x m``, ``m = 2 * (sensor_range // 2) + 1``)
  then its ``y``, ``x`` and hold duration: ``m^2 + 3`` values (28 for the default range 4);
- the reward is the report's list of shaped terms, each with a weight
  (:class:`~sb3_maddpg.envs.pressureplate.rewards.TimedRewardWeights`).

Movement, blocking and the shuffled move order are upstream's (see :mod:`.core`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces
from pettingzoo.utils import parallel_to_aec

from sb3_maddpg.envs.checks import integer_option
from sb3_maddpg.envs.pressureplate.base import PlateEnvBase
from sb3_maddpg.envs.pressureplate.core import PlateWorld
from sb3_maddpg.envs.pressureplate.geometry import UNREACHABLE, door_sides, goal_distance
from sb3_maddpg.envs.pressureplate.layouts import Layout, timed_layout
from sb3_maddpg.envs.pressureplate.rendering import render_world
from sb3_maddpg.envs.pressureplate.rewards import (
    TimedRewardWeights,
    timed_metrics,
    timed_reward_terms,
    weighted_sum,
)
from sb3_maddpg.envs.pressureplate.sensors import (
    CODE_AGENT,
    CODE_CLOSED_DOOR,
    CODE_GOAL,
    CODE_OPEN_DOOR,
    CODE_PLATE,
    CODE_WALL,
    N_CODES,
    WindowObserver,
    pad_grid,
    window_size,
)

#: Per agent: (plate index, hold steps). Plate 1 of the report is index 0, plate 2 index 1.
REPORT_PLATE_ACCESS: tuple[tuple[int, int], ...] = ((0, 5), (0, 12), (1, 17), (1, 5))
#: ``(step, fraction)``: by that step an agent should be within ``fraction * d_max`` of the goal zone.
DEFAULT_CHECKPOINTS: tuple[tuple[int, float], ...] = ((150, 2 / 3), (300, 1 / 3))


class PressurePlateTimedEnv(PlateEnvBase):
    """The timed-plate variant (see the module docstring).

    :param layout: a :class:`~sb3_maddpg.envs.pressureplate.layouts.Layout`, a text map (rows of
        :meth:`~sb3_maddpg.envs.pressureplate.layouts.Layout.from_ascii` symbols), or ``None`` for the
        report's 28x14 map
    :param plate_access: per agent ``(plate, hold_steps)`` (plate index from 0, or ``None`` for an
        agent that presses no plate); the number of agents is its length
    :param reward_weights: the shaped terms' weights, as
        :class:`~sb3_maddpg.envs.pressureplate.rewards.TimedRewardWeights` or a dict of overrides
    :param checkpoints: ``(step, fraction)`` pairs for the checkpoint penalty
    :param sensor_range: upstream's ``sensor_range`` (window side ``2 * (range // 2) + 1``)
    :param max_cycles: truncate episodes after this many steps (default 500)
    :param shuffle_starts: start the agents on a seeded random permutation of the start cells
    :param render_mode: ``None`` or ``"rgb_array"``
    :param global_state: expose ``state_space`` for :meth:`state` (agents' cells, doors, countdowns)
    """

    metadata = {**PlateEnvBase.metadata, "name": "pressureplate_timed_v0"}

    def __init__(
        self,
        layout: Layout | Sequence[str] | None = None,
        plate_access: Sequence[tuple[int | None, int]] = REPORT_PLATE_ACCESS,
        reward_weights: TimedRewardWeights | dict[str, float] | None = None,
        checkpoints: Sequence[tuple[int, float]] = DEFAULT_CHECKPOINTS,
        sensor_range: int = 4,
        max_cycles: int | None = 500,
        shuffle_starts: bool = True,
        render_mode: str | None = None,
        global_state: bool = False,
    ) -> None:
        if layout is None:
            layout = timed_layout()
        elif not isinstance(layout, Layout):
            layout = timed_layout(layout)
        can_press, hold_steps = _access_matrices(plate_access, layout.n_doors)
        world = PlateWorld(layout, can_press, hold_steps)
        super().__init__(world, max_cycles, shuffle_starts, render_mode, global_state)
        self.layout = layout
        self.plate_access = tuple(plate_access)
        self.weights = TimedRewardWeights.make(reward_weights)
        self.checkpoints = tuple((integer_option("checkpoint step", s, 0), float(f)) for s, f in checkpoints)
        self.sensor_range = sensor_range
        self.window = window_size(sensor_range)
        self.hold = world.hold_steps.max(axis=1)  # the duration each agent observes

        distance = goal_distance(world.wall, world.goal)
        starts = world.starts
        if (distance[starts[:, 1], starts[:, 0]] == UNREACHABLE).any():
            raise ValueError(f"Layout {layout.name!r}: some start cells cannot reach the goal zone.")
        self.max_distance = float(max(distance.max(), 1))
        self.distance = distance
        # Region labels with doors as barriers, and per door the region beyond it (towards the goal).
        self.regions, _, far_side = door_sides(world.wall, world.door_cells, distance)
        self.far_side = far_side.tolist()
        self._distance_flat = distance.reshape(-1).tolist()
        self._region_flat = self.regions.reshape(-1).tolist()

        base = np.zeros((world.height, world.width), dtype=np.float32)
        base[world.wall] = CODE_WALL
        base[world.goal] = CODE_GOAL
        base[world.plates[:, 1], world.plates[:, 0]] = CODE_PLATE
        base[world.door_mask] = CODE_CLOSED_DOOR
        self._base_codes = base.reshape(-1).tolist()
        padded = pad_grid(base, self.window, CODE_WALL)[None]
        self.observer = WindowObserver(padded, self.window, coords="yx", n_extra=1)
        self._hold_column = self.hold.astype(np.float32)
        self._drawn_agents: list[int] = []
        self._drawn_doors: list[bool] = [False] * world.n_doors

        m2 = self.window**2
        high = np.concatenate(
            [np.full(m2, N_CODES - 1), [world.height - 1, world.width - 1, max(int(self.hold.max()), 0)]]
        ).astype(np.float32)
        self.observation_spaces = {
            agent: spaces.Box(np.zeros_like(high), high, dtype=np.float32) for agent in self.possible_agents
        }
        self._weights = {k: v for k, v in self.weights.as_dict().items() if v}
        self._passed = [[False] * world.n_doors for _ in range(self.n_agents)]
        self._n_passed = 0
        self.last_reward_terms: dict[str, list[float]] = {}

    # -- observation ---------------------------------------------------------------------------
    def _draw_codes(self) -> None:
        """Redraw the cells whose code may have changed: where agents were and are, and doors that switched."""
        w = self.world
        if w.cells == self._drawn_agents and w.door_open == self._drawn_doors:
            return
        occupied = set(w.cells)
        dirty = occupied.union(self._drawn_agents)
        for cells, was_open, is_open in zip(w.door_flat_cells, self._drawn_doors, w.door_open, strict=True):
            if was_open != is_open:
                dirty.update(cells)
        buffer, centre, door_of, door_open, base = (
            self.observer.buffer,
            self.observer.centre,
            w.door_of,
            w.door_open,
            self._base_codes,
        )
        for c in dirty:
            if c in occupied:
                code = CODE_AGENT
            elif door_of[c] >= 0:
                code = CODE_OPEN_DOOR if door_open[door_of[c]] else CODE_CLOSED_DOOR
            else:
                code = base[c]
            buffer[centre[c]] = code  # layer 0 is the only layer
        self._drawn_agents = list(w.cells)
        self._drawn_doors = list(door_open)

    def _observe(self) -> np.ndarray:
        self._draw_codes()
        obs = self.observer.observe(self.world.cells)
        obs[:, -1] = self._hold_column
        return obs

    # -- reward and metrics --------------------------------------------------------------------
    def _on_reset(self) -> None:
        self._passed = [[False] * self.world.n_doors for _ in range(self.n_agents)]
        self._n_passed = 0
        self.last_reward_terms = {}
        # The code buffer still shows the last episode: redraw every door and agent cell.
        self._drawn_doors = [not v for v in self.world.door_open]

    def _door_passes(self) -> tuple[list[int], list[bool]]:
        """Per agent: the door it passed towards the goal for the first time in the last step (or -1),
        and whether it got into that doorway on its own countdown.

        The last presser of a door can only have entered its doorway while the door was open on its
        own press (a door that closed can only reopen through a new press), so "the agent was the
        door's last presser" is the test. Getting into the doorway in time is what counts: an agent
        caught in a doorway that closes may still walk out of it (upstream's rule).
        """
        w = self.world
        first_pass, countdown_pass = [-1] * self.n_agents, [False] * self.n_agents
        for i, (prev, cell) in enumerate(zip(w.prev_cells, w.cells, strict=True)):
            door = w.door_of[prev]
            # Leaving a doorway into the region beyond it is passing that door.
            if door >= 0 and self._region_flat[cell] == self.far_side[door] and not self._passed[i][door]:
                self._passed[i][door] = True
                self._n_passed += 1
                first_pass[i] = door
                countdown_pass[i] = w.last_presser_before[door] == i
        return first_pass, countdown_pass

    def _after_step(self) -> tuple[list[float], bool, dict[str, float]]:
        w = self.world
        first_pass, countdown_pass = self._door_passes()
        in_goal = w.in_goal()
        terms = timed_reward_terms(
            distance=[self._distance_flat[c] for c in w.cells],
            max_distance=self.max_distance,
            in_goal=in_goal,
            step=self.steps,
            checkpoints=self.checkpoints,
            pressing=w.pressing,
            first_pass=first_pass,
            countdown_pass=countdown_pass,
        )
        self.last_reward_terms = terms
        return weighted_sum(terms, self._weights), all(in_goal), self._metrics(in_goal)

    def _metrics(self, in_goal: list[bool] | None = None) -> dict[str, float]:
        w = self.world
        in_goal = w.in_goal() if in_goal is None else in_goal
        return timed_metrics(self.steps, sum(in_goal), self.n_agents, sum(w.door_open), self._n_passed)

    def _render_frame(self) -> np.ndarray:
        w = self.world
        plate_colours = self.n_agents + np.arange(w.n_doors)  # plates apart from the agents' colours
        return render_world(w, plate_colours=plate_colours, max_hold=w.hold_steps.max(axis=0, initial=0))


def _access_matrices(plate_access: Sequence[tuple[int | None, int]], n_plates: int) -> tuple[np.ndarray, np.ndarray]:
    """``(can_press, hold_steps)`` of shape ``(n_agents, n_plates)`` from per-agent ``(plate, hold)``."""
    if len(plate_access) < 2:
        raise ValueError(f"plate_access needs an entry per agent and at least two agents, got {list(plate_access)}.")
    can_press = np.zeros((len(plate_access), n_plates), dtype=bool)
    hold = np.zeros((len(plate_access), n_plates), dtype=np.int64)
    for i, entry in enumerate(plate_access):
        try:
            plate, steps = entry
        except (TypeError, ValueError) as err:
            raise ValueError(f"plate_access[{i}] must be a (plate, hold_steps) pair, got {entry!r}.") from err
        if plate is None:
            continue
        plate, steps = (
            integer_option(f"plate_access[{i}]'s plate", plate),
            integer_option(f"plate_access[{i}]'s hold_steps", steps, 0),
        )
        if not 0 <= plate < n_plates:
            raise ValueError(f"plate_access[{i}] names plate {plate}, but the layout has plates 0..{n_plates - 1}.")
        can_press[i, plate] = True
        hold[i, plate] = steps
    return can_press, hold


def parallel_env(**kwargs) -> PressurePlateTimedEnv:
    """``PressurePlateTimedEnv(**kwargs)``: the canonical PettingZoo parallel form."""
    return PressurePlateTimedEnv(**kwargs)


#: The environment class (PettingZoo's ``raw_env`` convention; here it is the parallel env).
raw_env = PressurePlateTimedEnv


def env(**kwargs):
    """The AEC form (``parallel_to_aec``, which adds PettingZoo's order-enforcing checks)."""
    return parallel_to_aec(parallel_env(**kwargs))
