"""Map analysis done once per layout: path lengths to the goal and which side of each door is which.

The timed variant's shaping needs both: its time penalty scales with an agent's path length to
the goal zone (walking round walls, through doors whether open or not), and its door rewards need
to know when an agent passes a door towards the goal.
"""

from __future__ import annotations

from collections import deque

import numpy as np

UNREACHABLE = -1


def _neighbours(x: int, y: int, width: int, height: int):
    for nx, ny in ((x, y - 1), (x, y + 1), (x - 1, y), (x + 1, y)):
        if 0 <= nx < width and 0 <= ny < height:
            yield nx, ny


def goal_distance(wall: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Shortest path length (4-neighbour moves) from every cell to the nearest goal cell.

    Doors count as passable. Walls and cells cut off from the goal read :data:`UNREACHABLE`.

    :param wall: ``bool (H, W)``
    :param goal: ``bool (H, W)``
    :return: ``int64 (H, W)``
    """
    height, width = wall.shape
    dist = np.full(wall.shape, UNREACHABLE, dtype=np.int64)
    queue: deque[tuple[int, int]] = deque()
    for y, x in zip(*np.nonzero(goal & ~wall), strict=True):
        dist[y, x] = 0
        queue.append((int(x), int(y)))
    while queue:
        x, y = queue.popleft()
        for nx, ny in _neighbours(x, y, width, height):
            if not wall[ny, nx] and dist[ny, nx] == UNREACHABLE:
                dist[ny, nx] = dist[y, x] + 1
                queue.append((nx, ny))
    return dist


def label_regions(blocked: np.ndarray) -> np.ndarray:
    """Label the 4-connected regions of free cells ``0, 1, ...``; blocked cells read -1."""
    height, width = blocked.shape
    labels = np.full(blocked.shape, -1, dtype=np.int64)
    n = 0
    for y0, x0 in zip(*np.nonzero(~blocked), strict=True):
        if labels[y0, x0] >= 0:
            continue
        labels[y0, x0] = n
        queue = deque([(int(x0), int(y0))])
        while queue:
            x, y = queue.popleft()
            for nx, ny in _neighbours(x, y, width, height):
                if not blocked[ny, nx] and labels[ny, nx] < 0:
                    labels[ny, nx] = n
                    queue.append((nx, ny))
        n += 1
    return labels


def door_sides(
    wall: np.ndarray, door_cells: list[np.ndarray], distance: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The regions on either side of each door: the far side is the one nearer the goal.

    :param wall: ``bool (H, W)``
    :param door_cells: per door, ``int (k, 2)`` cells ``x, y``
    :param distance: :func:`goal_distance` of the map
    :return: ``(regions, near, far)``: region labels of the map with doors as barriers
        (``int (H, W)``, door cells read -1), and per door the labels of its near and far side
    """
    height, width = wall.shape
    doors = np.zeros(wall.shape, dtype=bool)
    for cells in door_cells:
        doors[cells[:, 1], cells[:, 0]] = True
    regions = label_regions(wall | doors)
    near, far = [], []
    for k, cells in enumerate(door_cells):
        sides: dict[int, int] = {}  # region -> its smallest distance next to the door
        for x, y in cells.tolist():
            for nx, ny in _neighbours(x, y, width, height):
                region = int(regions[ny, nx])
                if region >= 0:
                    d = int(distance[ny, nx])
                    sides[region] = d if region not in sides else min(sides[region], d)
        if len(sides) != 2:
            raise ValueError(
                f"Door {k} must separate exactly two regions, but its cells touch {len(sides)}; "
                "put each door in a wall between two rooms."
            )
        (r1, d1), (r2, d2) = sides.items()
        near.append(r1 if d1 > d2 else r2)
        far.append(r2 if d1 > d2 else r1)
    return regions, np.asarray(near, dtype=np.int64), np.asarray(far, dtype=np.int64)
