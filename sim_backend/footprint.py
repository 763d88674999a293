"""The robot's rectangular footprint in the map: corners and overlap of two robots.

Used where robots meet: a fleet world's starts must not overlap (``world.py``) and the
simulator refuses a step that would push one robot's footprint into another's
(``fleet.py``). Exact for two oriented rectangles (separating axis test).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from eva_missions.robot import WAFFLE_PI, RobotSpec

Pose = Sequence[float]  # (x, y, yaw)


def corners(pose: Pose, spec: RobotSpec = WAFFLE_PI) -> list[tuple[float, float]]:
    """The footprint's four corners in map coordinates at ``pose``."""
    x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
    c, s = math.cos(yaw), math.sin(yaw)
    return [(x + c * px - s * py, y + s * px + c * py) for px, py in spec.footprint()]


def overlap(a: Pose, b: Pose, spec: RobotSpec = WAFFLE_PI, margin: float = 0.0) -> bool:
    """True when the footprints at poses ``a`` and ``b`` overlap (or come closer than
    ``margin`` metres along some axis: a margin > 0 grows both by ``margin / 2``)."""
    if math.hypot(a[0] - b[0], a[1] - b[1]) > 2.0 * spec.circumscribed_radius + margin:
        return False
    ca, cb = corners(a, spec), corners(b, spec)
    for yaw in (a[2], b[2]):
        for axis in ((math.cos(yaw), math.sin(yaw)), (-math.sin(yaw), math.cos(yaw))):
            pa = [px * axis[0] + py * axis[1] for px, py in ca]
            pb = [px * axis[0] + py * axis[1] for px, py in cb]
            if max(pa) + margin <= min(pb) or max(pb) + margin <= min(pa):
                return False  # a separating axis
    return True
