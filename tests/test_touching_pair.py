"""Objects that almost touch: a cylinder and a box 5 mm apart are two obstacles.

The scans come from the simulator's datasheet LiDAR (``standard``: range-dependent noise
and bias, dropouts, mixed pixels) driven round the objects with a small pose error, so
the split must hold on realistic data; single objects must not be split.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from eva_missions.gridmap import FREE, OCCUPIED, GridMap
from eva_missions.perception.expected_range import ExpectedRangeDetector
from eva_missions.perception.outline import split_circle
from sim_backend.geometry import Obstacle
from sim_backend.lidar import Lidar, LidarConfig

CENTRE = (2.5, 2.0)


def room() -> GridMap:
    """5 m x 4 m free room, 0.05 m cells, walled all round."""
    grid = np.full((80, 100), FREE, dtype=np.int8)
    grid[[0, -1], :] = OCCUPIED
    grid[:, [0, -1]] = OCCUPIED
    return GridMap(grid, 0.05, (0.0, 0.0))


def survey(obstacles: list[Obstacle], seed: int) -> ExpectedRangeDetector:
    """Drive twice round ``CENTRE`` at 1.1 m (scans every 3 degrees), as a robot circling
    the place would; the estimated pose carries a slowly varying 2 cm error."""
    static = room()
    lidar = Lidar(static, obstacles, LidarConfig.preset("standard"), rng=seed)
    detector = ExpectedRangeDetector(static)
    rng = np.random.default_rng(seed)
    err = np.zeros(3)
    for a in np.radians(np.arange(0.0, 720.0, 3.0)):
        x, y = CENTRE[0] + 1.1 * math.cos(a), CENTRE[1] + 1.1 * math.sin(a)
        yaw = a + math.pi / 2
        ranges = lidar.scan((x, y, yaw), velocity=(0.125, 0.125 / 1.1))
        err = 0.95 * err + rng.normal(0.0, [0.006, 0.006, 0.003])
        est = (x + err[0], y + err[1], yaw + err[2])
        detector.integrate(est, ranges, 0.0, lidar.angle_increment, 3.5, 0.02, 0.1)
    return detector


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_cylinder_and_box_5mm_apart_are_two_obstacles(seed: int) -> None:
    cyl = Obstacle("cylinder", (CENTRE[0] - 0.1, CENTRE[1]), radius=0.1)
    # The box's near face is 5 mm from the cylinder's surface.
    box_x = CENTRE[0] + 0.005 + 0.095
    box = Obstacle("box", (box_x, CENTRE[1]), size=(0.19, 0.25))
    found = survey([cyl, box], seed).detect()
    assert len(found) == 2, [(o.shape, round(o.x, 3), round(o.y, 3)) for o in found]
    circle = next(o for o in found if o.shape == "circle")
    other = next(o for o in found if o is not circle)
    assert math.dist((circle.x, circle.y), cyl.center) < 0.05
    assert circle.size == pytest.approx(0.2, abs=0.05)
    assert other.shape == "rectangle" and math.dist((other.x, other.y), box.center) < 0.07


@pytest.mark.parametrize(
    "obstacle",
    [
        Obstacle("box", CENTRE, size=(0.40, 0.31), yaw=0.3),
        Obstacle("box", CENTRE, size=(0.25, 0.19)),
        Obstacle("cylinder", CENTRE, radius=0.1),
        Obstacle("cylinder", CENTRE, radius=0.25),
    ],
)
def test_a_single_object_is_never_split(obstacle: Obstacle) -> None:
    found = survey([obstacle], 4).detect()
    assert len(found) == 1 and math.dist((found[0].x, found[0].y), obstacle.center) < 0.07


def test_split_circle_needs_both_parts() -> None:
    angles = np.linspace(0.0, 2 * math.pi, 200, endpoint=False)
    ring = np.column_stack([np.cos(angles), np.sin(angles)]) * 0.1
    sensors = ring * 10.0
    assert split_circle(ring, sensors) is None  # a whole cylinder: nothing to split off
    assert split_circle(ring[:10], sensors[:10]) is None  # too few points
