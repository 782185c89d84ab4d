"""Rendering helpers shared by the environments: numpy/OpenCV drawing, GIF export, the ``human`` window.

The drawing needs no display: frames are ``uint8`` RGB arrays ``(height, width, 3)``
(``render_mode="rgb_array"``). :class:`HumanWindow` shows such frames in a pygame window
(``render_mode="human"``; pygame-ce comes with mpe2), and is the only part that needs a display.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import cv2
import numpy as np

from sb3_maddpg.envs.checks import limited_option

Color = tuple[int, int, int]

#: The render modes of every environment: frames (headless) or a window.
RENDER_MODES = ("rgb_array", "human")
#: SDL's video drivers that show nothing (SDL picks "offscreen" itself where there is no display).
INVISIBLE_DRIVERS = ("offscreen", "dummy")

#: The largest ``render_size`` (a frame's side in pixels): a frame holds ``3 * render_size ** 2`` bytes
#: (48 MiB at the limit; ``render_size=100000`` asked for 30 GB).
MAX_RENDER_SIZE = 4096

WHITE: Color = (255, 255, 255)
BLACK: Color = (0, 0, 0)


def render_size_option(render_size: Any) -> int:
    """``render_size``: a whole number of pixels in ``[1, MAX_RENDER_SIZE]``."""
    why = "a frame holds 3 * render_size ** 2 bytes; sb3_maddpg.envs.rendering.MAX_RENDER_SIZE"
    return limited_option("render_size", render_size, MAX_RENDER_SIZE, why)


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


class HumanWindow:
    """A window that shows an env's RGB frames: its ``render_mode="human"``, drawn with pygame.

    Gymnasium's human mode draws without ``render()`` being called: an env calls :meth:`show_new`
    after each reset and step, and :meth:`show` from ``render()``. Each state is drawn once, so the
    ``render()`` that rl-zoo3's ``enjoy`` calls after every step costs nothing more, and the frame
    rate is held at ``fps``. The window opens with the first frame; one process shows one window.

    Where there is no display (a server, CI), SDL draws into an invisible "offscreen" surface:
    nothing fails and nothing is seen, so a warning says so, unless ``SDL_VIDEODRIVER`` was chosen
    (``SDL_VIDEODRIVER=dummy`` runs the human mode headless on purpose, as the tests do).

    :param title: the window's caption
    :param fps: frames per second at most (the env's ``metadata["render_fps"]``)
    """

    def __init__(self, title: str, fps: float = 10.0) -> None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        import pygame

        try:
            pygame.display.init()
        except pygame.error as error:
            raise RuntimeError(
                f"render_mode='human' opens a window, and pygame found no display ({error}). On a machine without "
                "a screen use render_mode='rgb_array' (sb3-maddpg record_video, or enjoy --no-render), or set "
                "SDL_VIDEODRIVER=dummy to run the human mode without showing it."
            ) from error
        if pygame.display.get_driver() in INVISIBLE_DRIVERS and "SDL_VIDEODRIVER" not in os.environ:
            warnings.warn(
                f"render_mode='human' found no display (SDL video driver {pygame.display.get_driver()!r}): nothing "
                "will be seen. Watch an agent with sb3-maddpg record_video (render_mode='rgb_array'), or pass "
                "--no-render to enjoy.",
                stacklevel=2,
            )
        self.title, self.fps = title, float(fps)
        self._pygame = pygame
        self._screen = None
        self._clock = pygame.time.Clock()
        self._shown = False
        #: How many frames the window has drawn.
        self.frames_shown = 0

    def show_new(self, draw: Callable[[], np.ndarray]) -> None:
        """Draw the env's new state (after a reset or a step)."""
        self._shown = False
        self.show(draw)

    def show(self, draw: Callable[[], np.ndarray]) -> None:
        """Draw the env's current state unless it is on screen already.

        :param draw: returns the state's RGB frame (the env's ``rgb_array`` rendering)
        """
        pygame = self._pygame
        pygame.event.pump()  # keeps the window responsive
        if self._shown:
            return
        frame = np.ascontiguousarray(draw()[..., :3])
        height, width = frame.shape[:2]
        if self._screen is None or self._screen.get_size() != (width, height):
            self._screen = pygame.display.set_mode((width, height))
            pygame.display.set_caption(self.title)
        pygame.surfarray.blit_array(self._screen, frame.swapaxes(0, 1))
        pygame.display.flip()
        self._clock.tick(self.fps)
        self._shown = True
        self.frames_shown += 1

    def close(self) -> None:
        if self._screen is not None:
            self._pygame.display.quit()
            self._screen = None


def human_window(render_mode: str | None, title: str, fps: float = 10.0) -> HumanWindow | None:
    """A :class:`HumanWindow` for ``render_mode="human"``, ``None`` for the other modes."""
    return HumanWindow(title, fps) if render_mode == "human" else None
