"""PressurePlate layouts: the upstream linear levels, a generator for larger ones, and the timed variant's map.

Coordinates follow upstream (uoe-agents/pressureplate, MIT, Trevor McInroe 2021): a cell is ``(x, y)``
with the origin at the top-left corner, ``x`` counting columns to the right and ``y`` rows downwards, so
the cell ``(x, y)`` is ``grid[y, x]``.

A layout is plain data (:class:`Layout`). The upstream four-, five- and six-agent levels are copied
verbatim from upstream's ``assets.py`` (:data:`UPSTREAM_LINEAR`); :func:`linear_layout` reproduces them
exactly and continues the pattern for any number of agents. Maps can also be written as text
(:meth:`Layout.from_ascii`), which is how the timed variant's 28x14 map (:data:`TIMED_MAP`) is given.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

Cell = tuple[int, int]

#: Text-map symbols (see :meth:`Layout.from_ascii`).
FLOOR, WALL, GOAL, START = ".", "#", "G", "S"
PLATE_SYMBOLS = "123456789"  # plate k is the digit k + 1
DOOR_SYMBOLS = "ABCDEFGHI"  # door k is the letter chr(ord("A") + k); it is opened by plate k

# The upstream levels, verbatim from uoe-agents/pressureplate ``pressureplate/assets.py`` (``LINEAR``).
# Doors are lists of ``[[x1, x2, ...], [y1, y2, ...]]`` as upstream writes them.
UPSTREAM_LINEAR: dict[int, dict[str, list]] = {
    4: {
        "WALLS": [
            [0, 11], [1, 11], [2, 11], [3, 11], [4, 11], [5, 11], [8, 11],
            [0, 7], [1, 7], [4, 7], [5, 7], [6, 7], [7, 7], [8, 7],
            [0, 3], [1, 3], [2, 3], [3, 3], [4, 3], [5, 3], [8, 3],
        ],
        "DOORS": [[[6, 7], [11, 11]], [[2, 3], [7, 7]], [[6, 7], [3, 3]]],
        "PLATES": [[7, 13], [2, 9], [7, 5]],
        "AGENTS": [[5, 13], [5, 12], [4, 13], [4, 12]],
        "GOAL": [[3, 1]],
    },
    5: {
        "WALLS": [
            [0, 15], [1, 15], [5, 15], [6, 15], [7, 15], [8, 15],
            [0, 11], [1, 11], [2, 11], [3, 11], [4, 11], [8, 11],
            [0, 7], [1, 7], [5, 7], [6, 7], [7, 7], [8, 7],
            [0, 3], [1, 3], [2, 3], [3, 3], [4, 3], [8, 3],
        ],
        "DOORS": [[[2, 3, 4], [15, 15, 15]], [[5, 6, 7], [11, 11, 11]], [[2, 3, 4], [7, 7, 7]], [[5, 6, 7], [3, 3, 3]]],
        "PLATES": [[2, 17], [7, 13], [2, 9], [7, 5]],
        "AGENTS": [[6, 16], [5, 17], [5, 16], [4, 17], [4, 16]],
        "GOAL": [[3, 1]],
    },
    6: {
        "WALLS": [
            [0, 19], [1, 19], [2, 19], [3, 19], [4, 19], [8, 19],
            [0, 15], [1, 15], [5, 15], [6, 15], [7, 15], [8, 15],
            [0, 11], [1, 11], [2, 11], [3, 11], [4, 11], [8, 11],
            [0, 7], [1, 7], [5, 7], [6, 7], [7, 7], [8, 7],
            [0, 3], [1, 3], [2, 3], [3, 3], [4, 3], [8, 3],
        ],
        "DOORS": [
            [[5, 6, 7], [19, 19, 19]],
            [[2, 3, 4], [15, 15, 15]],
            [[5, 6, 7], [11, 11, 11]],
            [[2, 3, 4], [7, 7, 7]],
            [[5, 6, 7], [3, 3, 3]],
        ],
        "PLATES": [[7, 21], [2, 17], [7, 13], [2, 9], [7, 5]],
        "AGENTS": [[6, 21], [6, 20], [5, 21], [5, 20], [4, 21], [4, 20]],
        "GOAL": [[3, 1]],
    },
}  # fmt: skip


@dataclass(frozen=True)
class Layout:
    """One PressurePlate level: a grid, its walls, doors, plates, goal cells and start cells.

    Door ``k`` is opened by plate ``k``. Which agents may press which plate is the environment's
    business (upstream: plate ``k`` by agent ``k`` only), not the layout's.

    :param name: a short name, used in error messages and the docs
    :param height: number of rows
    :param width: number of columns
    :param walls: wall cells ``(x, y)``
    :param doors: for each door, its cells ``(x, y)``
    :param plates: for each door, the cell ``(x, y)`` of the plate that opens it
    :param goals: the goal cells (upstream: a single cell; the timed variant: a zone)
    :param starts: the start cell of each agent, one per agent
    """

    name: str
    height: int
    width: int
    walls: tuple[Cell, ...]
    doors: tuple[tuple[Cell, ...], ...]
    plates: tuple[Cell, ...]
    goals: tuple[Cell, ...]
    starts: tuple[Cell, ...]

    def __post_init__(self) -> None:
        if self.height < 1 or self.width < 1:
            raise ValueError(
                f"Layout {self.name!r}: height and width must be positive, got {self.height}x{self.width}."
            )
        if len(self.doors) != len(self.plates):
            raise ValueError(
                f"Layout {self.name!r} has {len(self.doors)} doors but {len(self.plates)} plates: each door needs "
                "exactly one plate (door k is opened by plate k)."
            )
        if not self.goals:
            raise ValueError(f"Layout {self.name!r} has no goal cell.")
        if not self.starts:
            raise ValueError(f"Layout {self.name!r} has no start cell.")
        if any(len(door) == 0 for door in self.doors):
            raise ValueError(f"Layout {self.name!r} has a door without cells.")
        groups = {
            "walls": self.walls,
            "doors": tuple(c for door in self.doors for c in door),
            "plates": self.plates,
            "goals": self.goals,
            "starts": self.starts,
        }
        owner: dict[Cell, str] = {}
        for kind, cells in groups.items():
            for cell in cells:
                x, y = cell
                if not (0 <= x < self.width and 0 <= y < self.height):
                    raise ValueError(
                        f"Layout {self.name!r}: {kind} cell {cell} lies outside the {self.width}x{self.height} grid."
                    )
                # Agents may start on goal cells; everything else must be disjoint.
                if cell in owner and {owner[cell], kind} != {"goals", "starts"}:
                    raise ValueError(f"Layout {self.name!r}: cell {cell} is both {owner[cell]} and {kind}.")
                owner.setdefault(cell, kind)

    @property
    def n_starts(self) -> int:
        return len(self.starts)

    @property
    def n_doors(self) -> int:
        return len(self.doors)

    @classmethod
    def from_ascii(cls, name: str, rows: Sequence[str]) -> Layout:
        """Read a layout from a text map, one string per row (top row first).

        Symbols: ``.`` floor, ``#`` wall, ``G`` goal cell, ``S`` start cell (agents take them in
        row-major order), ``1``-``9`` plate ``k - 1``, ``A``-``I`` a cell of the door opened by plate
        ``1``-``9`` (``A`` with ``1``). Spaces are ignored, so rows can be spaced for reading.

        :param name: the layout's name
        :param rows: the map rows, all of the same width
        """
        rows = [row.replace(" ", "") for row in rows]
        if not rows or any(len(row) != len(rows[0]) for row in rows):
            raise ValueError(
                f"Layout {name!r}: the map rows must all have the same width, got {[len(r) for r in rows]}."
            )
        walls, goals, starts = [], [], []
        plates: dict[int, Cell] = {}
        doors: dict[int, list[Cell]] = {}
        for y, row in enumerate(rows):
            for x, symbol in enumerate(row):
                if symbol == WALL:
                    walls.append((x, y))
                elif symbol == GOAL:
                    goals.append((x, y))
                elif symbol == START:
                    starts.append((x, y))
                elif symbol in PLATE_SYMBOLS:
                    k = PLATE_SYMBOLS.index(symbol)
                    if k in plates:
                        raise ValueError(f"Layout {name!r}: plate {symbol!r} appears twice ({plates[k]} and {(x, y)}).")
                    plates[k] = (x, y)
                elif symbol in DOOR_SYMBOLS:
                    doors.setdefault(DOOR_SYMBOLS.index(symbol), []).append((x, y))
                elif symbol != FLOOR:
                    raise ValueError(
                        f"Layout {name!r}: unknown symbol {symbol!r} at {(x, y)}; use one of "
                        f"'{FLOOR}{WALL}{GOAL}{START}', plates 1-9 and doors A-I."
                    )
        n = len(plates)
        if sorted(plates) != list(range(n)) or sorted(doors) != list(range(n)):
            raise ValueError(
                f"Layout {name!r}: plates {sorted(k + 1 for k in plates)} and doors "
                f"{sorted(DOOR_SYMBOLS[k] for k in doors)} must match and be numbered from 1 / A without gaps."
            )
        return cls(
            name=name,
            height=len(rows),
            width=len(rows[0]),
            walls=tuple(walls),
            doors=tuple(tuple(doors[k]) for k in range(n)),
            plates=tuple(plates[k] for k in range(n)),
            goals=tuple(goals),
            starts=tuple(starts),
        )

    def to_ascii(self) -> list[str]:
        """The layout as a text map (the inverse of :meth:`from_ascii`, up to the start order)."""
        grid = [[FLOOR] * self.width for _ in range(self.height)]
        for x, y in self.walls:
            grid[y][x] = WALL
        for x, y in self.goals:
            grid[y][x] = GOAL
        for x, y in self.starts:
            grid[y][x] = START
        for k, door in enumerate(self.doors):
            for x, y in door:
                grid[y][x] = DOOR_SYMBOLS[k]
        for k, (x, y) in enumerate(self.plates):
            grid[y][x] = PLATE_SYMBOLS[k]
        return ["".join(row) for row in grid]


def upstream_linear_layout(n_agents: int) -> Layout:
    """The upstream table for 4, 5 or 6 agents, converted to a :class:`Layout` without changes."""
    if n_agents not in UPSTREAM_LINEAR:
        raise ValueError(
            f"Upstream has linear layouts for 4, 5 and 6 agents only, not {n_agents}; use linear_layout()."
        )
    table = UPSTREAM_LINEAR[n_agents]
    return Layout(
        name=f"linear-{n_agents}p",
        height=4 * n_agents - 1,  # upstream registers heights 15, 19 and 23
        width=9,
        walls=tuple((x, y) for x, y in table["WALLS"]),
        doors=tuple(tuple(zip(xs, ys, strict=True)) for xs, ys in table["DOORS"]),
        plates=tuple((x, y) for x, y in table["PLATES"]),
        goals=tuple((x, y) for x, y in table["GOAL"]),
        starts=tuple((x, y) for x, y in table["AGENTS"]),
    )


def linear_layout(n_agents: int, door_width: int | None = None) -> Layout:
    """Generate the linear level for ``n_agents`` agents, continuing upstream's pattern.

    The grid is 9 wide and ``4 n - 1`` high: ``n`` rooms of three rows separated by walls at
    ``y = 3 + 4 k``. Door ``k`` (counted from the bottom) is on the right (``x = 8 - w .. 7``) or the
    left (``x = 2 .. 1 + w``), alternating so that the top wall's door is on the right; plate ``k`` is
    in the middle row of room ``k`` on its door's side; the goal is ``(3, 1)``; the agents start in
    the bottom room from ``(4, ·)`` rightwards, two per column, the last agent at ``(4, b)``.
    For 4, 5 and 6 agents this gives exactly the upstream levels (doors 2 wide for 4 agents, 3 wide
    otherwise, as upstream).

    :param n_agents: number of agents (2 to 26): there are ``n - 1`` plate/door pairs, and the
        last agent's target is the goal
    :param door_width: door width in cells (1 to 3); default 2 for four agents, else 3, as upstream
    """
    if not 2 <= n_agents <= 26:
        raise ValueError(f"linear_layout needs 2 to 26 agents (they all start in the bottom room), got {n_agents}.")
    if door_width is None:
        door_width = 2 if n_agents == 4 else 3
    if not 1 <= door_width <= 3:
        raise ValueError(f"door_width must be 1, 2 or 3 (the walls leave room for 3), got {door_width}.")
    width, height = 9, 4 * n_agents - 1
    walls, doors, plates = [], [], []
    for k in range(n_agents - 1):
        wall_y = height - 4 - 4 * k
        right = (n_agents - 2 - k) % 2 == 0
        door_xs = list(range(8 - door_width, 8)) if right else list(range(2, 2 + door_width))
        doors.append(tuple((x, wall_y) for x in door_xs))
        walls.extend((x, wall_y) for x in range(width) if x not in door_xs)
        plates.append((7 if right else 2, wall_y + 2))
    bottom = height - 3  # the bottom room's top row
    candidates = [(x, y) for x in (4, 5, 6, 7, 8, 3, 2, 1, 0) for y in (bottom, bottom + 1)]
    candidates += [(x, bottom + 2) for x in (4, 5, 6, 7, 8, 3, 2, 1, 0)]
    free = [cell for cell in candidates if cell not in plates]
    starts = tuple(reversed(free[:n_agents]))
    return Layout(
        name=f"linear-{n_agents}p",
        height=height,
        width=width,
        walls=tuple(walls),
        doors=tuple(doors),
        plates=tuple(plates),
        goals=((3, 1),),
        starts=starts,
    )


_LINEAR_NAME = re.compile(r"^linear-(\d+)p$")


def named_layout(name: str) -> Layout:
    """A layout by name: ``linear-4p``, ``linear-5p``, ``linear-6p`` (upstream) or ``linear-<n>p``."""
    match = _LINEAR_NAME.match(name)
    if match is None:
        raise ValueError(f"Unknown PressurePlate layout {name!r}: use 'linear-<n>p' (for example 'linear-4p').")
    n_agents = int(match.group(1))
    if n_agents in UPSTREAM_LINEAR:
        return upstream_linear_layout(n_agents)
    return linear_layout(n_agents)


#: The timed variant's map: 28 rows by 14 columns, three zones stacked bottom to top.
#: Plate 1 (start zone) opens door A; plate 2 (middle zone) opens door B; the top three rows
#: are the goal zone. The plates are placed so that only one of each pair of agents can hold
#: its door long enough to get through itself (see ``docs/envs/pressureplate.rst``):
#: plate 1 is 10 moves from door A (agent 1 holds 12 steps, agent 0 only 5), plate 2 is 13
#: moves from door B (agent 2 holds 17 steps, agent 3 only 5).
TIMED_MAP: tuple[str, ...] = (
    "GGGGGGGGGGGGGG",  # 0  goal zone
    "GGGGGGGGGGGGGG",  # 1
    "GGGGGGGGGGGGGG",  # 2
    "..............",  # 3  top zone
    "..............",  # 4
    "..............",  # 5
    "..............",  # 6
    "..............",  # 7
    "..............",  # 8
    "#BBB##########",  # 9  door B (plate 2)
    "..............",  # 10 middle zone
    "..............",  # 11
    "..............",  # 12
    "..............",  # 13
    "...........2..",  # 14 plate 2
    "..............",  # 15
    "..............",  # 16
    "..............",  # 17
    "##########AAA#",  # 18 door A (plate 1)
    "..............",  # 19 start zone
    "..............",  # 20
    "..............",  # 21
    "....1.........",  # 22 plate 1
    "..............",  # 23
    "..............",  # 24
    "..............",  # 25
    "........SSSS..",  # 26 start cells
    "..............",  # 27
)


def timed_layout(rows: Sequence[str] = TIMED_MAP) -> Layout:
    """The timed variant's layout (by default the 28x14 :data:`TIMED_MAP`)."""
    return Layout.from_ascii("timed-28x14" if tuple(rows) == TIMED_MAP else "timed-custom", rows)


def as_array(cells: Sequence[Cell]) -> np.ndarray:
    """Cells as an ``int64`` array of shape ``(k, 2)`` with columns ``x, y``."""
    return np.asarray(cells, dtype=np.int64).reshape(-1, 2)
