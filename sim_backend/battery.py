"""Battery model: a full charge lasts about 2 h of typical operation, charging takes 2.5 h.

Drain per second = idle drain (electronics, sensors) + a part proportional to ``|v|``
(driving) + a part proportional to ``|w|`` (turning). The three are calibrated so that
typical operation (``TYPICAL_V``, ``TYPICAL_W``: the teleop defaults) empties a full
battery in ``WAFFLE_PI.battery_hours``; standing idle lasts twice as long. Charging
fills an empty battery in ``WAFFLE_PI.charge_hours`` (net, while standing).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from eva_missions.robot import WAFFLE_PI

TYPICAL_V = 0.125  # m/s
TYPICAL_W = 0.5  # rad/s
IDLE_SHARE = 0.5  # of the typical drain: electronics, LiDAR, computer
ANGULAR_SHARE = 0.15  # of the typical drain: turning (the rest is driving)


@dataclass
class Battery:
    """State of charge ``level`` in [0, 1]; ``charging`` is the state of the last update."""

    level: float = 1.0
    hours: float = WAFFLE_PI.battery_hours
    charge_hours: float = WAFFLE_PI.charge_hours
    charging: bool = False

    def __post_init__(self) -> None:
        if not (0.0 <= self.level <= 1.0):
            raise ValueError(f"battery level must be in [0, 1], got {self.level}")
        if not (self.hours > 0 and self.charge_hours > 0):
            raise ValueError("battery hours and charge_hours must be > 0")

    def drain_rate(self, v: float, w: float) -> float:
        """Fraction of a full charge used per second at twist ``(v, w)``."""
        typical = 1.0 / (self.hours * 3600.0)
        idle = IDLE_SHARE * typical
        per_v = (1.0 - IDLE_SHARE - ANGULAR_SHARE) * typical / TYPICAL_V
        per_w = ANGULAR_SHARE * typical / TYPICAL_W
        return idle + per_v * abs(v) + per_w * abs(w)

    def update(self, dt: float, v: float = 0.0, w: float = 0.0, charging: bool = False) -> float:
        """Advance ``dt`` seconds at twist ``(v, w)``; returns the new level.

        While charging the level rises at ``1 / charge_hours`` (net), less whatever
        driving adds beyond idle.
        """
        if not (dt >= 0 and math.isfinite(dt)):
            raise ValueError(f"battery dt must be a finite number >= 0, got {dt}")
        self.charging = bool(charging)
        if charging:
            motion = self.drain_rate(v, w) - self.drain_rate(0.0, 0.0)
            rate = 1.0 / (self.charge_hours * 3600.0) - motion
        else:
            rate = -self.drain_rate(v, w)
        self.level = min(max(self.level + rate * dt, 0.0), 1.0)
        return self.level

    @property
    def empty(self) -> bool:
        return self.level <= 0.0

    def time_left(self, v: float = TYPICAL_V, w: float = TYPICAL_W) -> float:
        """Seconds until empty if the robot kept this twist."""
        return self.level / self.drain_rate(v, w)

    def to_message(self, t: float) -> dict:
        """Shaped like ROS ``sensor_msgs/BatteryState`` (percentage in 0..1)."""
        return {
            "header": {"stamp": float(t), "frame_id": "base_link"},
            "percentage": float(self.level),
            "charging": self.charging,
            "time_left_s": float(self.time_left()),
        }
