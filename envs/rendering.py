"""Headless rendering helpers shared by the environments: numpy/OpenCV drawing and GIF export.

Nothing here opens a window or needs a display (no pygame, no pyglet). Frames are ``uint8``
RGB arrays ``(height, width, 3)``.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence

import cv2
import numpy as np

Color = tuple[int, int, int]

WHITE: Color = (255, 255, 255)
BLACK: Color = (0, 0, 0)


def save_gif(frames: Iterable[np.ndarray], path: str | os.PathLike, fps: float = 10.0) -> str:
    """Write RGB frames as a looping GIF.

    :param frames: ``uint8`` arrays ``(height, width, 3)`` of one size, e.g. from ``env.render()``
    :param path: where to write (the folder is created)
    :param fps: frames per second
    :return: the path written
    """
    import imageio.v3 as iio

    stack = np.asarray(list(frames))
    if stack.ndim != 4 or stack.shape[-1] not in (3, 4) or len(stack) == 0:
        raise ValueError(
            f"save_gif needs a non-empty sequence of (height, width, 3) frames of one size, got an array of shape "
            f"{stack.shape}; render with render_mode='rgb_array'."
        )
    if fps <= 0:
        raise ValueError(f"fps must be positive, got {fps}.")
    path = os.fspath(path)
    folder = os.path.dirname(path)
    if folder:
        os.makedirs(folder, exist_ok=True)
    # Pillow's GIF writer takes the frame duration in milliseconds.
    iio.imwrite(path, stack.astype(np.uint8), extension=".gif", duration=1000.0 / fps, loop=0)
    return path


def blank_canvas(height: int, width: int, color: Color = WHITE) -> np.ndarray:
    """A ``uint8 (height, width, 3)`` frame filled with one colour."""
    canvas = np.empty((height, width, 3), dtype=np.uint8)
    canvas[:] = color
    return canvas


class WorldView:
    """Maps world coordinates (y up) to pixels (y down) for a square world box centred on ``center``.

    :param size: frame side in pixels
    :param half_range: the world half-width shown, so ``[-half_range, half_range]`` fills the frame
    :param center: world point at the frame's centre
    """

    def __init__(self, size: int, half_range: float, center: Sequence[float] = (0.0, 0.0)) -> None:
        if size < 8:
            raise ValueError(f"A frame needs at least 8 pixels a side, got {size}.")
        if half_range <= 0:
            raise ValueError(f"half_range must be positive, got {half_range}.")
        self.size = int(size)
        self.half_range = float(half_range)
        self.center = np.asarray(center, dtype=np.float64)
        self.scale = self.size / (2.0 * self.half_range)

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        """World ``(..., 2)`` to integer pixel ``(..., 2)`` coordinates ``(column, row)``."""
        p = (np.asarray(points, dtype=np.float64) - self.center) * self.scale
        cols = p[..., 0] + self.size / 2.0
        rows = self.size / 2.0 - p[..., 1]
        return np.rint(np.stack([cols, rows], axis=-1)).astype(np.int32)

    def to_pixel_length(self, length: float, minimum: int = 1) -> int:
        return max(minimum, round(length * self.scale))


def draw_polygon(
    canvas: np.ndarray,
    view: WorldView,
    rings: Sequence[np.ndarray],
    fill: Color | None = (225, 225, 225),
    outline: Color | None = (40, 40, 40),
    thickness: int = 2,
) -> np.ndarray:
    """Draw a polygon with optional holes (outer ring first) in place; holes stay unfilled."""
    pixel_rings = [view.to_pixels(r).reshape(-1, 1, 2) for r in rings]
    if fill is not None:
        cv2.fillPoly(canvas, pixel_rings, fill, lineType=cv2.LINE_AA)
    if outline is not None:
        cv2.polylines(canvas, pixel_rings, True, outline, thickness, lineType=cv2.LINE_AA)
    return canvas


def draw_circles(
    canvas: np.ndarray,
    view: WorldView,
    centers: np.ndarray,
    radii: np.ndarray | float,
    colors: Sequence[Color] | Color,
    border: Color | None = BLACK,
    min_radius: int = 3,
) -> np.ndarray:
    """Draw filled circles (world centres and radii) with a thin border, in place.

    :param min_radius: smallest radius in pixels, so that small agents stay visible
    """
    centers = np.asarray(centers, dtype=np.float64).reshape(-1, 2)
    radii = np.broadcast_to(np.asarray(radii, dtype=np.float64), (len(centers),))
    if len(colors) == 3 and isinstance(colors[0], (int, np.integer)):
        colors = [colors] * len(centers)  # one colour for all
    pixels = view.to_pixels(centers)
    for (col, row), radius, color in zip(pixels, radii, colors, strict=True):
        r = view.to_pixel_length(radius, minimum=min_radius)
        cv2.circle(canvas, (int(col), int(row)), r, tuple(int(c) for c in color), -1, lineType=cv2.LINE_AA)
        if border is not None:
            cv2.circle(canvas, (int(col), int(row)), r, border, 1, lineType=cv2.LINE_AA)
    return canvas


def draw_text(canvas: np.ndarray, text: str, origin: tuple[int, int] = (6, 16), color: Color = BLACK) -> np.ndarray:
    """Write one line of small text in place (OpenCV's Hershey font)."""
    cv2.putText(canvas, text, origin, cv2.FONT_HERSHEY_SIMPLEX, 0.45, color, 1, lineType=cv2.LINE_AA)
    return canvas
