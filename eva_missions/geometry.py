"""Plane geometry of the map frame: angles, headings and yaw quaternions.

The one home of these small helpers for the executive, the skills, the simulator and the
bridges. Frames: map coordinates in metres, x to the right, y up; yaw and headings in
radians, counter-clockwise from +x. Angles are wrapped to ``[-pi, pi)``: ``pi`` itself
becomes ``-pi``, so a heading has exactly one representation.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import numpy.typing as npt


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped to ``[-pi, pi)``, the same direction."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def wrap_angles(angles: npt.ArrayLike) -> np.ndarray:
    """:func:`wrap_angle` of every element of an array (a new array, same shape)."""
    wrapped: np.ndarray = (np.asarray(angles) + np.pi) % (2.0 * np.pi) - np.pi
    return wrapped


def angle_between(a: float, b: float) -> float:
    """The smallest unsigned angle (rad, in ``[0, pi]``) between directions ``a`` and ``b``."""
    return abs(wrap_angle(a - b))


def heading_to(origin: Sequence[float], target: Sequence[float]) -> float:
    """The heading (rad) from ``origin`` ``(x, y, ...)`` toward ``target``; 0 when they coincide."""
    return math.atan2(target[1] - origin[1], target[0] - origin[0])


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """The yaw (rad, rotation about +z) of a unit quaternion ``(x, y, z, w)``.

    The z-y-x (yaw, pitch, roll) decomposition's yaw: for a quaternion that turns about
    +z only, ``2 * atan2(z, w)`` wrapped; a tilted one gives the yaw of its heading.
    """
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> tuple[float, float, float, float]:
    """The unit quaternion ``(x, y, z, w)`` of a turn by ``yaw`` (rad) about +z."""
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))
