"""PressurePlate observations: square windows around every agent, cut from a padded grid at once.

The upstream observation (uoe-agents/pressureplate, MIT) is a window of ``m x m`` cells,
``m = 2 * (sensor_range // 2) + 1``, centred on the agent, of the layers agents, plates, doors and
goal, flattened one layer after the other, followed by the agent's ``(x, y)``. Cells beyond the
grid read 0, except in the walls layer, where they read 1 (the grid's edge blocks like a wall).
The timed variant uses one layer of cell codes instead, followed by ``y``, ``x`` and the agent's
hold duration.

:class:`WindowObserver` keeps the padded layers and the coordinates in one flat buffer, with a
table, built once, of where each cell's whole observation lies in it: the observations of all
agents are then one gather, ``buffer[table[cells]]``. :func:`windows` is the direct (slower)
numpy formulation, kept as the reference the tests compare against.
"""

from __future__ import annotations

import numpy as np

from sb3_maddpg.envs.checks import integer_option

#: Cell codes of the timed variant's single-layer observation. They extend upstream's
#: ``_get_flat_grid`` codes (0 empty, 1 agent, 2 plate, 3 wall, 4 closed door, 5 goal) with 6 for
#: an open door, which upstream drew as empty. Beyond the grid reads as wall.
CODE_EMPTY, CODE_AGENT, CODE_PLATE, CODE_WALL, CODE_CLOSED_DOOR, CODE_GOAL, CODE_OPEN_DOOR = range(7)
N_CODES = 7


#: The widest ``sensor_range``: each agent's window is ``m x m`` per layer and the grids are padded by ``m // 2``
#: cells (``sensor_range=10000`` took about 7 GB and ended in ``MemoryError``).
MAX_SENSOR_RANGE = 100


def window_size(sensor_range: int) -> int:
    """Upstream's window side ``m``: ``2 * (sensor_range // 2) + 1`` (5 for the default range 4).

    :raises ValueError: for a range that is not a whole number in ``[0, MAX_SENSOR_RANGE]``
    """
    sensor_range = integer_option("sensor_range", sensor_range, 0)
    if sensor_range > MAX_SENSOR_RANGE:
        raise ValueError(
            f"sensor_range={sensor_range} is above the limit of {MAX_SENSOR_RANGE} (each agent's window and the padded "
            "grids grow with its square; sb3_maddpg.envs.pressureplate.sensors.MAX_SENSOR_RANGE)."
        )
    return 2 * (sensor_range // 2) + 1


def pad_grid(grid: np.ndarray, size: int, fill: float) -> np.ndarray:
    """Pad the last two axes of ``grid`` by ``size // 2`` cells of ``fill``."""
    pad = size // 2
    widths = [(0, 0)] * (grid.ndim - 2) + [(pad, pad), (pad, pad)]
    return np.pad(grid, widths, constant_values=fill)


def windows(padded: np.ndarray, positions: np.ndarray, size: int) -> np.ndarray:
    """Cut a ``size x size`` window centred on each position out of a padded grid.

    :param padded: ``(..., height + size - 1, width + size - 1)``: the grid padded by ``size // 2``
        cells on every side (leading axes are layers)
    :param positions: ``int (n, 2)``, columns ``x, y`` in unpadded coordinates
    :param size: the window side (odd)
    :return: ``(n, ..., size, size)``
    """
    offsets = np.arange(size)
    # In padded coordinates the window of (x, y) starts at (x, y) itself.
    rows = positions[:, 1, None, None] + offsets[None, :, None]
    cols = positions[:, 0, None, None] + offsets[None, None, :]
    view = padded[..., rows, cols]  # (..., n, size, size)
    return np.moveaxis(view, -3, 0) if padded.ndim > 2 else view


class WindowObserver:
    """All agents' window observations in one gather.

    :param padded_layers: ``float32 (n_layers, H + m - 1, W + m - 1)``: the initial padded layers
        (copied; update them with :meth:`set_cell`)
    :param size: the window side ``m``
    :param coords: ``"xy"`` (upstream) or ``"yx"`` (the timed variant): which coordinates follow the window
    :param n_extra: trailing zero columns for per-agent values the caller fills in
    """

    def __init__(self, padded_layers: np.ndarray, size: int, coords: str = "xy", n_extra: int = 0) -> None:
        if coords not in ("xy", "yx"):
            raise ValueError(f"coords must be 'xy' or 'yx', got {coords!r}.")
        n_layers, hp, wp = padded_layers.shape
        pad = size // 2
        height, width = hp - 2 * pad, wp - 2 * pad
        self.size, self.pad, self.padded_width = size, pad, wp
        self.layer_stride = hp * wp
        n_cells = height * width
        ys, xs = np.divmod(np.arange(n_cells), width)
        # Buffer: the padded layers, then x and y of every cell, then a zero for the extra columns.
        coord_base = n_layers * self.layer_stride
        self.buffer = np.concatenate(
            [padded_layers.astype(np.float32).reshape(-1), xs, ys, np.zeros(1)], dtype=np.float32
        )
        window = (np.arange(size)[:, None] * wp + np.arange(size)[None, :]).reshape(-1)
        per_layer = (np.arange(n_layers)[:, None] * self.layer_stride + window[None, :]).reshape(-1)
        start = ys * wp + xs  # the top-left of a cell's window, in padded coordinates
        x_col, y_col = coord_base + np.arange(n_cells), coord_base + n_cells + np.arange(n_cells)
        tail = [x_col, y_col] if coords == "xy" else [y_col, x_col]
        tail += [np.full(n_cells, len(self.buffer) - 1)] * n_extra
        self.table = np.concatenate([start[:, None] + per_layer[None, :], np.stack(tail, axis=1)], axis=1)
        # The buffer position of cell c's centre in layer 0.
        self.centre = ((ys + pad) * wp + xs + pad).tolist()
        self.dim = self.table.shape[1]

    def set_cell(self, layer: int, cell: int, value: float) -> None:
        """Write ``value`` at flat cell ``cell`` (``y * width + x``) of ``layer``."""
        self.buffer[layer * self.layer_stride + self.centre[cell]] = value

    def observe(self, cells: list[int]) -> np.ndarray:
        """``float32 (n, dim)``: the observation of an agent in each of ``cells``."""
        return self.buffer.take(self.table.take(cells, axis=0))

    def layer(self, index: int) -> np.ndarray:
        """A view of padded layer ``index``, ``(H + m - 1, W + m - 1)``."""
        stride = self.layer_stride
        return self.buffer[index * stride : (index + 1) * stride].reshape(-1, self.padded_width)
