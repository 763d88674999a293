"""Where a differential-drive robot is after holding one twist: the constant-twist arc.

Holding ``(v, w)`` from ``(x, y, yaw)`` for ``t`` seconds (``t < 0``: run backwards, as
the LiDAR's de-skewing does) ends on a circle of radius ``v / w``, or on a straight line
when the robot does not turn. The controller's look-ahead, the circling activity's
collision check, and the rotating LiDAR's beam origins all use this one model.
"""

from __future__ import annotations

import math

import numpy as np

# Below this turn rate (rad/s) the arc is taken as straight: the arc formula's
# cancellation would then cost more precision than the straight line's error (under a
# micrometre over a second).
STRAIGHT_BELOW = 1e-6


def hold_twist(
    x: float, y: float, yaw: float, v: float, w: float, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, y, yaw)`` arrays: the pose after holding ``(v, w)`` for each of ``times``
    (seconds; yaw not wrapped)."""
    headings = yaw + w * times
    if abs(w) < STRAIGHT_BELOW:
        return x + v * times * math.cos(yaw), y + v * times * math.sin(yaw), headings
    radius = v / w
    return (
        x + radius * (np.sin(headings) - math.sin(yaw)),
        y - radius * (np.cos(headings) - math.cos(yaw)),
        headings,
    )
