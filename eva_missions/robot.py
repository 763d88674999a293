"""The robot's physical description (TurtleBot3 Waffle Pi): one source of truth."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class RobotSpec:
    max_linear: float = 0.26  # m/s
    max_angular: float = 1.82  # rad/s
    length: float = 0.281  # m, along x
    width: float = 0.306  # m, along y
    camera_hfov_deg: float = 62.2
    camera_vfov_deg: float = 48.8
    lidar_height: float = 0.13  # m above the floor
    battery_hours: float = 2.0
    charge_hours: float = 2.5

    @property
    def inscribed_radius(self) -> float:
        return min(self.length, self.width) / 2.0

    @property
    def circumscribed_radius(self) -> float:
        return math.hypot(self.length, self.width) / 2.0

    def footprint(self) -> list[tuple[float, float]]:
        """Footprint corners in the robot frame (x forward, y left)."""
        hl, hw = self.length / 2.0, self.width / 2.0
        return [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]


WAFFLE_PI = RobotSpec()
