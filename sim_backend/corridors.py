"""S-shaped corridor test maps: a straight leg, a 90-degree left turn, a leg, a 90-degree
right turn and a last leg, all ``width`` wide, walled in, unknown outside.

Like the corridor study of the original (narrow points at the turns), at widths such as
0.6, 0.7 and 0.9 m. The corridor's edges lie on cell boundaries, so the free width is
exactly ``width`` when it is a multiple of the resolution (0.6, 0.7 and 0.9 m are at
0.05 m and 0.02 m). The robot starts on the centre line of the first leg, facing along
it, and the goal is on the centre line of the last leg.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from eva_missions.gridmap import FREE, OCCUPIED, UNKNOWN, GridMap


@dataclass(frozen=True)
class CorridorCase:
    """A corridor map with its start pose (x, y, yaw) and goal pose (x, y, yaw)."""

    map: GridMap
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    width: float
    centreline: tuple[tuple[float, float], ...]


def s_corridor(
    width: float,
    resolution: float = 0.05,
    legs: tuple[float, float, float] = (2.0, 1.5, 2.0),
    wall: float = 0.15,
    end_margin: float = 0.5,
) -> CorridorCase:
    """The S-shaped corridor of the module docstring.

    ``legs``: centre-line lengths of the three legs (m); ``wall``: wall thickness;
    ``end_margin``: free corridor behind the start and beyond the goal. The start is at
    (0, 0) facing +x; the middle leg runs +y; the goal faces +x.
    """
    if width <= 0 or resolution <= 0 or min(legs) <= width:
        raise ValueError("width and resolution must be > 0, and each leg longer than width")
    l1, l2, l3 = legs
    line = ((-end_margin, 0.0), (l1, 0.0), (l1, l2), (l1 + l3 + end_margin, l2))
    pad = wall + 2 * resolution
    xmin, xmax = line[0][0] - width / 2 - pad, line[-1][0] + width / 2 + pad
    ymin, ymax = -width / 2 - pad, l2 + width / 2 + pad
    ox, oy = _snap(xmin, resolution), _snap(ymin, resolution)
    nx = int(np.ceil((xmax - ox) / resolution))
    ny = int(np.ceil((ymax - oy) / resolution))
    xs = ox + (np.arange(nx) + 0.5) * resolution
    ys = oy + (np.arange(ny) + 0.5) * resolution
    free = np.zeros((ny, nx), dtype=bool)
    for (x0, y0), (x1, y1) in zip(line[:-1], line[1:], strict=True):
        # Each leg is a rectangle reaching width/2 past its end points: square corners.
        in_x = (xs >= min(x0, x1) - width / 2) & (xs < max(x0, x1) + width / 2)
        in_y = (ys >= min(y0, y1) - width / 2) & (ys < max(y0, y1) + width / 2)
        free |= in_y[:, None] & in_x[None, :]
    k = 2 * int(round(wall / resolution)) + 1
    walls = cv2.dilate(free.astype(np.uint8), np.ones((k, k), np.uint8)).astype(bool) & ~free
    grid = np.full((ny, nx), UNKNOWN, dtype=np.int8)
    grid[walls] = OCCUPIED
    grid[free] = FREE
    start = (0.0, 0.0, 0.0)
    goal = (l1 + l3, l2, 0.0)
    return CorridorCase(GridMap(grid, resolution, (ox, oy)), start, goal, width, line)


def _snap(value: float, resolution: float) -> float:
    """Round down to a multiple of the resolution, so corridor edges fall on cell edges."""
    return float(np.floor(value / resolution + 1e-9) * resolution)
