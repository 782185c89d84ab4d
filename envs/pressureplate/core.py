"""The PressurePlate grid core: agents moving on a grid with walls, plates and doors.

It knows nothing of rewards or observations. Both the upstream environment and the timed
variant use it; they differ only in who may press which plate and for how long a plate keeps
its door open after the presser leaves (``hold_steps``: 0 everywhere reproduces upstream, where
a door is open exactly while its agent stands on its plate).

Movement follows upstream (uoe-agents/pressureplate, MIT, Trevor McInroe 2021): agents move one
at a time in a freshly shuffled order; a move is blocked by the grid edge, a wall, a closed door
or another agent (at its position at that moment, so an agent may step into a cell that an
earlier mover has just left); plates and doors are updated after everyone has moved. An agent
standing in a doorway when its door closes stays there and may walk out (upstream's behaviour).

Why plain Python lists: a step touches a handful of agents, and blocking is sequential by
nature (each move depends on the moves before it in the order). On the project's 2-core
machines one numpy call costs 2-9 microseconds while a Python operation on a small int costs
about 0.1, so the step works on flat cell indices (``y * width + x``) in lists and tables built
once per layout; numpy is used where it pays, for the observation windows of all agents at once
(:mod:`.sensors`). Array views of the state (:attr:`PlateWorld.pos` ...) are built on demand.
"""

from __future__ import annotations

import numpy as np

from sb3_maddpg.envs.pressureplate.layouts import Layout, as_array

#: Actions as upstream numbers them.
UP, DOWN, LEFT, RIGHT, NOOP = range(5)
N_ACTIONS = 5
#: ``(dx, dy)`` per action: up is ``y - 1`` (row 0 is the top).
ACTION_DELTAS = ((0, -1), (0, 1), (-1, 0), (1, 0), (0, 0))
NO_DOOR = -1


class PlateWorld:
    """Grid state and dynamics of one PressurePlate level.

    State, as flat cell indices ``c = y * width + x``: :attr:`cells` (each agent's cell),
    :attr:`door_open`, :attr:`door_timer` (steps a released door stays open), :attr:`last_presser`
    (per door, the agent that pressed its plate last, or -1) and :attr:`pressing` (per agent, the
    plate it is holding down, or -1). The ``*_before`` copies and :attr:`prev_cells` keep what the
    last step's moves started from.

    :param layout: the level
    :param can_press: ``bool (n_agents, n_plates)``: whether agent ``i`` opens door ``p`` by standing on plate ``p``
    :param hold_steps: ``int (n_agents, n_plates)``: for how many steps door ``p`` stays open after agent
        ``i`` steps off plate ``p`` (0: it closes at once, as upstream)
    """

    def __init__(self, layout: Layout, can_press: np.ndarray, hold_steps: np.ndarray) -> None:
        self.layout = layout
        self.height, self.width = h, w = layout.height, layout.width
        self.n_doors = layout.n_doors
        can_press = np.asarray(can_press, dtype=bool)
        hold_steps = np.asarray(hold_steps, dtype=np.int64)
        if can_press.ndim != 2 or can_press.shape[1] != self.n_doors or hold_steps.shape != can_press.shape:
            raise ValueError(
                f"can_press and hold_steps must both have shape (n_agents, {self.n_doors}) for layout "
                f"{layout.name!r}, got {can_press.shape} and {hold_steps.shape}."
            )
        if (hold_steps < 0).any():
            raise ValueError(f"hold_steps must be >= 0, got {hold_steps.tolist()}.")
        self.n_agents = can_press.shape[0]
        if self.n_agents > layout.n_starts:
            raise ValueError(
                f"Layout {layout.name!r} has {layout.n_starts} start cells, too few for {self.n_agents} agents."
            )
        self.can_press = can_press
        self.hold_steps = np.where(can_press, hold_steps, 0)
        self._can_press = can_press.tolist()
        self._hold = self.hold_steps.tolist()

        # Boolean maps (numpy, for observations, rendering and analysis).
        self.wall = np.zeros((h, w), dtype=bool)
        walls = as_array(layout.walls)
        self.wall[walls[:, 1], walls[:, 0]] = True
        self.door_id = np.full((h, w), NO_DOOR, dtype=np.int64)
        self.door_cells = [as_array(door) for door in layout.doors]
        for k, cells in enumerate(self.door_cells):
            self.door_id[cells[:, 1], cells[:, 0]] = k
        self.door_mask = self.door_id != NO_DOOR
        self.plates = as_array(layout.plates)
        self.goal = np.zeros((h, w), dtype=bool)
        goals = as_array(layout.goals)
        self.goal[goals[:, 1], goals[:, 0]] = True
        self.starts = as_array(layout.starts)

        # Flat tables for the step.
        self.cell_xy = [(c % w, c // w) for c in range(h * w)]
        self.door_of = self.door_id.reshape(-1).tolist()
        self.goal_flat = self.goal.reshape(-1).tolist()
        self.plate_cell = (self.plates[:, 1] * w + self.plates[:, 0]).tolist()
        self.door_flat_cells = [(cells[:, 1] * w + cells[:, 0]).tolist() for cells in self.door_cells]
        self.start_cells = (self.starts[:, 1] * w + self.starts[:, 0]).tolist()
        wall = self.wall.reshape(-1).tolist()
        # target[c][a]: the cell action a leads to from c, or -1 where the edge or a wall blocks it
        # (noop is never a move).
        self.target = []
        for c in range(h * w):
            x, y = c % w, c // w
            row = []
            for dx, dy in ACTION_DELTAS[:NOOP]:
                nx, ny = x + dx, y + dy
                inside = 0 <= nx < w and 0 <= ny < h
                row.append(ny * w + nx if inside and not wall[ny * w + nx] else -1)
            row.append(-1)
            self.target.append(tuple(row))

        # State (set by reset).
        n, k = self.n_agents, self.n_doors
        self.cells: list[int] = self.start_cells[:n]
        self.prev_cells: list[int] = list(self.cells)
        self.door_open = [False] * k
        self.door_timer = [0] * k
        self.last_presser = [-1] * k
        self.pressing = [-1] * n
        self.door_open_before = [False] * k
        self.last_presser_before = [-1] * k

    # -- state ---------------------------------------------------------------------------
    def reset(self, start_order: list[int] | np.ndarray | None = None) -> None:
        """Place agent ``i`` on start cell ``start_order[i]`` (default: cell ``i``), all doors closed."""
        order = range(self.n_agents) if start_order is None else [int(i) for i in start_order]
        self.cells = [self.start_cells[i] for i in order]
        self.prev_cells = list(self.cells)
        k = self.n_doors
        self.door_open = [False] * k
        self.door_timer = [0] * k
        self.last_presser = [-1] * k
        self.door_open_before = [False] * k
        self.last_presser_before = [-1] * k
        self._update_plates()

    def set_state(self, positions, door_open=None) -> None:
        """Put the agents at ``positions`` (``(n, 2)``, columns ``x, y``); for tests and scripted scenes.

        Countdowns restart at 0; the doors follow from the plates unless ``door_open`` is given.
        """
        positions = np.asarray(positions, dtype=np.int64).reshape(self.n_agents, 2)
        if ((positions < 0) | (positions >= [self.width, self.height])).any():
            raise ValueError(f"Positions must lie inside the {self.width}x{self.height} grid: {positions.tolist()}.")
        cells = (positions[:, 1] * self.width + positions[:, 0]).tolist()
        if len(set(cells)) != self.n_agents:
            raise ValueError(f"Two agents cannot share a cell: {positions.tolist()}.")
        if self.wall[positions[:, 1], positions[:, 0]].any():
            raise ValueError(f"An agent cannot stand in a wall: {positions.tolist()}.")
        self.cells = cells
        self.prev_cells = list(cells)
        self.door_timer = [0] * self.n_doors
        self.last_presser = [-1] * self.n_doors
        self._update_plates()
        if door_open is not None:
            self.door_open = [bool(v) for v in door_open]

    # -- dynamics ------------------------------------------------------------------------
    def step(self, actions: list[int], order: list[int]) -> None:
        """Move every agent by its action, one at a time in ``order``, then update plates and doors.

        :param actions: per agent an action in ``0..4`` (up, down, left, right, noop)
        :param order: a permutation of the agents: who moves first
        """
        self.door_open_before = list(self.door_open)
        self.last_presser_before = list(self.last_presser)
        cells = self.cells
        self.prev_cells = list(cells)
        target, door_of, door_open = self.target, self.door_of, self.door_open
        occupied = set(cells)
        for i in order:
            t = target[cells[i]][actions[i]]
            if t < 0 or t in occupied:  # edge, wall or noop; another agent
                continue
            door = door_of[t]
            if door >= 0 and not door_open[door]:  # a closed door
                continue
            occupied.discard(cells[i])
            occupied.add(t)
            cells[i] = t
        self._update_plates()

    def _update_plates(self) -> None:
        agent_at = {c: i for i, c in enumerate(self.cells)}
        pressing = [-1] * self.n_agents
        for p, cell in enumerate(self.plate_cell):
            i = agent_at.get(cell, -1)
            if i >= 0 and self._can_press[i][p]:
                # Pressed: open, and the countdown restarts at the presser's hold time.
                pressing[i] = p
                self.door_open[p] = True
                self.door_timer[p] = self._hold[i][p]
                self.last_presser[p] = i
            else:
                # Released: open while the countdown is positive; it ticks down once per step, so a
                # door whose presser stepped off at step t is open after steps t .. t + hold - 1.
                timer = self.door_timer[p]
                self.door_open[p] = timer > 0
                self.door_timer[p] = timer - 1 if timer > 0 else 0
        self.pressing = pressing

    # -- views ---------------------------------------------------------------------------
    @property
    def pos(self) -> np.ndarray:
        """``int64 (n_agents, 2)``: each agent's ``(x, y)`` (a fresh array)."""
        return np.array([self.cell_xy[c] for c in self.cells], dtype=np.int64).reshape(self.n_agents, 2)

    @property
    def prev_pos(self) -> np.ndarray:
        """``int64 (n_agents, 2)``: each agent's ``(x, y)`` before the last step."""
        return np.array([self.cell_xy[c] for c in self.prev_cells], dtype=np.int64).reshape(self.n_agents, 2)

    def xy(self) -> list[tuple[int, int]]:
        """Each agent's ``(x, y)`` as Python ints."""
        return [self.cell_xy[c] for c in self.cells]

    def in_goal(self) -> list[bool]:
        """Per agent: whether it stands on a goal cell."""
        goal = self.goal_flat
        return [goal[c] for c in self.cells]

    def closed_door_cells(self) -> np.ndarray:
        """``bool (height, width)``: cells of doors that are closed now."""
        closed = np.zeros((self.height, self.width), dtype=bool)
        for k, cells in enumerate(self.door_cells):
            if not self.door_open[k]:
                closed[cells[:, 1], cells[:, 0]] = True
        return closed
