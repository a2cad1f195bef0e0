"""The camera of the viewer tests and its pinhole projection, written independently of viser's camera code."""

from __future__ import annotations

import numpy as np

WIDTH, HEIGHT, FOV = 960, 720, 0.04  # px, px, rad (vertical)
DISTANCE = 20.0  # m from the target: nearly orthographic, so a box's or ellipsoid's pixel centroid is its centre's image
DIRECTION = np.array([-0.3, -0.5, 1.0]) / np.linalg.norm([-0.3, -0.5, 1.0])  # from the target towards the camera


def camera(target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, target) of the test camera looking at `target`."""
    return target + DISTANCE * DIRECTION, target


def project(points: np.ndarray, position: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Pinhole image (u right, v down, px) of inertial points seen from `position` looking at `target`, Z up."""
    forward = (target - position) / np.linalg.norm(target - position)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    p = points - position
    x, y, z = p @ right, p @ down, p @ forward
    focal = 0.5 * HEIGHT / np.tan(0.5 * FOV)
    return np.column_stack([0.5 * WIDTH + focal * x / z, 0.5 * HEIGHT + focal * y / z])


def drawn_centroid(image: np.ndarray) -> tuple[np.ndarray, int]:
    """(u, v) centroid of the pixels that are not the white background (pixel (i, j) covers [j, j + 1) x [i, i + 1):
    its centre is at + 0.5), and their count."""
    pixels = np.argwhere(np.any(image < 250, axis=2))
    return (pixels.mean(axis=0)[::-1] + 0.5 if len(pixels) else np.full(2, np.nan)), len(pixels)
