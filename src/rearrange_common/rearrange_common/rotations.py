"""Rotations about the vertical axis: objects rest on their supports, so the actors turn,
shift and compare them by a yaw alone. One definition, so that every module agrees on the
sign (counter-clockwise seen from above, x towards y)."""

from __future__ import annotations

import math

import numpy as np


def planar(yaw: float) -> np.ndarray:
    """(2, 2) rotation by ``yaw`` rad in the x-y plane: ``planar(a) @ v`` turns v by a."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def about_z(yaw: float) -> np.ndarray:
    """(3, 3) rotation by ``yaw`` rad about z."""
    R = np.eye(3)
    R[:2, :2] = planar(yaw)
    return R
