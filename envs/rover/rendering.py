"""Headless drawing of the rover domain with OpenCV (no display, no pygame)."""

from __future__ import annotations

import cv2
import numpy as np

_BACKGROUND = (245, 245, 240)
_POI_WAITING = (200, 60, 60)  # red: not observed yet
_POI_OBSERVED = (40, 160, 60)  # green: observed this episode
_ROVER = (40, 90, 200)


def draw_world(
    rover_positions: np.ndarray,
    poi_positions: np.ndarray,
    observed: np.ndarray,
    width: float,
    height: float,
    activation_distance: float,
    size: int = 400,
) -> np.ndarray:
    """Draw rovers, POIs and their activation circles as an RGB image.

    :param rover_positions: ``(n_rovers, 2)`` world positions
    :param poi_positions: ``(n_pois, 2)`` world positions
    :param observed: ``(n_pois,)`` whether each POI was observed this episode
    :param width: world width
    :param height: world height
    :param activation_distance: radius of the circle drawn around each POI
    :param size: the longer image side in pixels
    :return: ``(rows, cols, 3)`` uint8 image; y grows upward in the world, downward in the image
    """
    scale = size / max(width, height)
    cols, rows = max(1, round(width * scale)), max(1, round(height * scale))
    image = np.full((rows, cols, 3), _BACKGROUND, dtype=np.uint8)

    def pixel(point: np.ndarray) -> tuple[int, int]:
        return round(point[0] * scale), round((height - point[1]) * scale)

    for position, seen in zip(poi_positions, observed, strict=True):
        colour = _POI_OBSERVED if seen else _POI_WAITING
        cv2.circle(image, pixel(position), max(1, int(activation_distance * scale)), colour, 1, cv2.LINE_AA)
        cv2.circle(image, pixel(position), max(2, size // 80), colour, -1, cv2.LINE_AA)
    for position in rover_positions:
        cv2.circle(image, pixel(position), max(2, size // 60), _ROVER, -1, cv2.LINE_AA)
    return image
