"""Headless ``rgb_array`` rendering of a PressurePlate grid with plain numpy drawing (no icons, no window).

Walls are dark grey, goal cells gold, plate ``k`` a square in plate colour ``k`` (its door the
same colour, solid when closed and pale when open), agents discs in their own colour. A bar on a
plate shows how much of its door's countdown is left (timed variant).
"""

from __future__ import annotations

import numpy as np

from sb3_maddpg.envs.pressureplate.core import PlateWorld

BACKGROUND = np.array([245, 245, 240], dtype=np.uint8)
GRID_LINE = np.array([215, 215, 210], dtype=np.uint8)
WALL = np.array([70, 70, 75], dtype=np.uint8)
GOAL = np.array([240, 200, 60], dtype=np.uint8)
#: Distinct colours (tab10), reused cyclically for agents and for plates/doors.
PALETTE = np.array(
    [
        [31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
        [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207],
    ],
    dtype=np.uint8,
)  # fmt: skip


def _disc(size: int) -> np.ndarray:
    centre = (size - 1) / 2
    yy, xx = np.mgrid[:size, :size]
    return (xx - centre) ** 2 + (yy - centre) ** 2 <= (0.38 * size) ** 2


def _pale(colour: np.ndarray) -> np.ndarray:
    return (0.35 * colour + 0.65 * 255).astype(np.uint8)


def render_world(
    world: PlateWorld, cell: int = 24, plate_colours: np.ndarray | None = None, max_hold: np.ndarray | None = None
) -> np.ndarray:
    """Draw the world as ``uint8 (height * cell, width * cell, 3)``.

    :param world: the grid to draw
    :param cell: pixels per cell
    :param plate_colours: ``(n_plates,)`` palette index of each plate (default: plate ``k`` has colour ``k``)
    :param max_hold: ``(n_plates,)`` the longest hold time per plate, to scale the countdown bars
    """
    h, w = world.height, world.width
    # Draw at one pixel per cell, then scale up; the details go on top at full resolution.
    base = np.broadcast_to(BACKGROUND, (h, w, 3)).copy()
    base[world.wall] = WALL
    base[world.goal] = GOAL
    colours = PALETTE[(np.arange(world.n_doors) if plate_colours is None else plate_colours) % len(PALETTE)]
    closed = world.closed_door_cells()
    for k, cells in enumerate(world.door_cells):
        base[cells[:, 1], cells[:, 0]] = colours[k] if not world.door_open[k] else _pale(colours[k])
    img = np.repeat(np.repeat(base, cell, axis=0), cell, axis=1)
    img[::cell, :] = GRID_LINE
    img[:, ::cell] = GRID_LINE

    inset = max(cell // 5, 1)
    for k, (x, y) in enumerate(world.plates.tolist()):
        y0, x0 = y * cell, x * cell
        img[y0 + inset : y0 + cell - inset, x0 + inset : x0 + cell - inset] = colours[k]
        if max_hold is not None and max_hold[k] > 0 and world.door_timer[k] > 0:
            frac = min(world.door_timer[k] / max_hold[k], 1.0)
            img[y0 + cell - inset : y0 + cell - 1, x0 + 1 : x0 + 1 + max(int(frac * (cell - 2)), 1)] = WALL
    disc = _disc(cell)
    for i, (x, y) in enumerate(world.pos.tolist()):
        patch = img[y * cell : (y + 1) * cell, x * cell : (x + 1) * cell]
        patch[disc] = PALETTE[i % len(PALETTE)]
        if closed[y, x]:  # caught in a doorway that has closed: a dark rim marks it
            patch[:2, :] = WALL
            patch[-2:, :] = WALL
    return img
