"""Collaborative drawing on digit contours: image tracing and image filling (Nataraj and Pai 2019)."""

from sb3_maddpg.envs.drawing.digits import (
    ContourError,
    Polygon,
    image_to_polygon,
    load_digit_images,
    load_mnist_5k,
    load_sklearn_digits,
)
from sb3_maddpg.envs.drawing.image_drawing_v0 import ImageDrawingEnv

__all__ = [
    "ContourError",
    "ImageDrawingEnv",
    "Polygon",
    "image_to_polygon",
    "load_digit_images",
    "load_mnist_5k",
    "load_sklearn_digits",
]
