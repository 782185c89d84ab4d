"""PressurePlate (upstream rules) as a PettingZoo ``ParallelEnv``.

A port of uoe-agents/pressureplate (MIT, Copyright (c) 2021 Trevor McInroe; licence text in
``LICENSE-pressureplate`` next to this file) to the current PettingZoo API, with the observations
of all agents cut in one numpy gather, and with upstream's observation bugs fixed:

- the agents layer is redrawn from the agents' positions every step (upstream never updated it
  after reset, so it showed the start cells for ever);
- the doors layer shows closed doors only, so an open door reads 0 (upstream always showed 1);
- the walls layer, computed but left out upstream, can be added with ``include_walls=True``;
- the move order and the start cells come from the env's seeded generator (upstream used the
  unseeded global ``np.random`` and carried the last step's order over to the next reset).

The rest is as upstream: agent ``i`` opens door ``i`` while it stands on plate ``i``; the last
agent must reach the goal; the episode ends when any agent stands on the goal. Upstream has no
time limit: here episodes are truncated after ``max_cycles`` steps (default 500, the horizon
used with PressurePlate in the literature, e.g. pymarlzooplus's configuration).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from pettingzoo.utils import parallel_to_aec

from sb3_maddpg.envs.checks import number_option
from sb3_maddpg.envs.pressureplate.base import PlateEnvBase
from sb3_maddpg.envs.pressureplate.core import PlateWorld
from sb3_maddpg.envs.pressureplate.layouts import Layout, named_layout
from sb3_maddpg.envs.pressureplate.rewards import REWARD_VERSIONS, room_table, upstream_metrics, upstream_rewards
from sb3_maddpg.envs.pressureplate.sensors import WindowObserver, pad_grid, window_size

#: Layer order of the observation window (walls only with ``include_walls=True``).
LAYERS = ("agents", "plates", "doors", "goal")
_AGENTS, _PLATES, _DOORS, _GOAL, _WALLS = range(5)


class PressurePlateEnv(PlateEnvBase):
    """PressurePlate with upstream's rules (see the module docstring).

    Agent ``i`` (``agent_0`` ...) can press plate ``i`` only; the last agent has no plate and its
    target is the goal. Actions ``Discrete(5)``: up, down, left, right, noop.

    Observation (``float32``): for ``m = 2 * (sensor_range // 2) + 1``, the ``m x m`` windows of the
    layers agents, plates, doors (closed ones), goal (and walls), each flattened row by row, then the
    agent's ``x`` and ``y``: ``4 m^2 + 2`` values (102 for the default range 4), ``5 m^2 + 2`` with walls.

    :param layout: ``"linear-4p"``, ``"linear-5p"``, ``"linear-6p"`` (upstream), ``"linear-<n>p"``
        (generated, see :func:`~sb3_maddpg.envs.pressureplate.layouts.linear_layout`) or a
        :class:`~sb3_maddpg.envs.pressureplate.layouts.Layout` with ``n_agents - 1`` plates
        behind horizontal walls
    :param sensor_range: upstream's ``sensor_range`` (window side ``2 * (range // 2) + 1``)
    :param include_walls: add the walls layer (outside the grid reads as wall)
    :param reward_version: ``"code"`` (upstream's code, default) or ``"readme"`` (upstream's README)
    :param distance_scale: divisor of the in-room distance in the reward (upstream: 10)
    :param max_cycles: truncate episodes after this many steps (``None``: no limit, as upstream)
    :param shuffle_starts: start the agents on a seeded random permutation of the layout's start
        cells (upstream's effective behaviour after its first episode); ``False``: agent ``i`` on cell ``i``
    :param render_mode: ``None`` or ``"rgb_array"``
    :param global_state: expose ``state_space`` for :meth:`state` (agents' cells, doors, countdowns)
    """

    metadata = {**PlateEnvBase.metadata, "name": "pressureplate_v0"}

    def __init__(
        self,
        layout: str | Layout = "linear-4p",
        sensor_range: int = 4,
        include_walls: bool = False,
        reward_version: str = "code",
        distance_scale: float = 10.0,
        max_cycles: int | None = 500,
        shuffle_starts: bool = True,
        render_mode: str | None = None,
        global_state: bool = False,
    ) -> None:
        layout = named_layout(layout) if isinstance(layout, str) else layout
        if reward_version not in REWARD_VERSIONS:
            raise ValueError(f"reward_version must be one of {REWARD_VERSIONS}, got {reward_version!r}.")
        distance_scale = number_option("distance_scale", distance_scale, 0, strictly=True)
        n_agents = layout.n_doors + 1
        if layout.n_starts < n_agents:
            raise ValueError(
                f"Layout {layout.name!r} has {layout.n_doors} plates, so {n_agents} agents, but only "
                f"{layout.n_starts} start cells; add start cells."
            )
        # Upstream: plate k is pressed by agent k alone, and its door closes as soon as the agent leaves.
        can_press = np.eye(n_agents, layout.n_doors, dtype=bool)
        world = PlateWorld(layout, can_press, np.zeros((n_agents, layout.n_doors), dtype=np.int64))
        super().__init__(world, max_cycles, shuffle_starts, render_mode, global_state)
        self.layout = layout
        self.sensor_range = sensor_range
        self.include_walls = bool(include_walls)
        self.reward_version = reward_version
        self.distance_scale = float(distance_scale)

        self.window = window_size(sensor_range)
        self.layer_names = LAYERS + (("walls",) if self.include_walls else ())
        self.observer = WindowObserver(self._initial_layers(), self.window, coords="xy")
        self._door_flat_cells = world.door_flat_cells
        self._drawn_doors: list[bool] = []
        self._drawn_agents: list[int] = []
        wall_rows = sorted({y for _, y in layout.walls})
        self.n_rooms = len(wall_rows) + 1
        self.room_of_row = room_table(world.height, wall_rows)
        self.targets = [tuple(p) for p in world.plates.tolist()] + [layout.goals[0]]

        n_cells = len(self.layer_names) * self.window**2
        high = np.concatenate([np.ones(n_cells), [world.width - 1, world.height - 1]]).astype(np.float32)
        self.observation_spaces = {
            agent: spaces.Box(np.zeros_like(high), high, dtype=np.float32) for agent in self.possible_agents
        }
        self._furthest_room = 0

    def _initial_layers(self) -> np.ndarray:
        """The padded layers with the static ones drawn (plates, goal, walls); agents and doors come later."""
        w = self.world
        layers = np.zeros((len(self.layer_names), w.height, w.width), dtype=np.float32)
        layers[_PLATES][w.plates[:, 1], w.plates[:, 0]] = 1.0
        layers[_GOAL] = w.goal
        padded = pad_grid(layers, self.window, 0.0)
        if self.include_walls:
            # Beyond the grid reads as wall, as upstream pads its walls layer with ones.
            padded[_WALLS] = pad_grid(w.wall.astype(np.float32), self.window, 1.0)
        return padded

    def _draw_dynamic_layers(self) -> None:
        """Redraw the agents layer and the doors layer from the state (the upstream bug fix)."""
        w, observer = self.world, self.observer
        if w.cells != self._drawn_agents:
            for c in self._drawn_agents:
                observer.set_cell(_AGENTS, c, 0.0)
            for c in w.cells:
                observer.set_cell(_AGENTS, c, 1.0)
            self._drawn_agents = list(w.cells)
        if w.door_open != self._drawn_doors:
            for cells, is_open in zip(self._door_flat_cells, w.door_open, strict=True):
                for c in cells:
                    observer.set_cell(_DOORS, c, 0.0 if is_open else 1.0)
            self._drawn_doors = list(w.door_open)

    def _observe(self) -> np.ndarray:
        self._draw_dynamic_layers()
        return self.observer.observe(self.world.cells)

    def _on_reset(self) -> None:
        self._furthest_room = 0

    def _after_step(self) -> tuple[list[float], bool, dict[str, float]]:
        w = self.world
        xy = w.xy()
        rooms = [self.room_of_row[y] for _, y in xy]
        rewards = upstream_rewards(xy, self.targets, rooms, self.n_rooms, self.reward_version, self.distance_scale)
        return rewards, any(w.in_goal()), self._metrics(rooms)

    def _metrics(self, rooms: list[int] | None = None) -> dict[str, float]:
        w = self.world
        if rooms is None:
            rooms = [self.room_of_row[y] for _, y in w.xy()]
        self._furthest_room = max(self._furthest_room, *rooms)
        return upstream_metrics(self.steps, sum(w.in_goal()), sum(w.door_open), self._furthest_room)


def parallel_env(**kwargs) -> PressurePlateEnv:
    """``PressurePlateEnv(**kwargs)``: the canonical PettingZoo parallel form."""
    return PressurePlateEnv(**kwargs)


#: The environment class (PettingZoo's ``raw_env`` convention; here it is the parallel env).
raw_env = PressurePlateEnv


def env(**kwargs):
    """The AEC form (``parallel_to_aec``, which adds PettingZoo's order-enforcing checks)."""
    return parallel_to_aec(parallel_env(**kwargs))
