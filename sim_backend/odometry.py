"""Wheel odometry with drift: the odometry motion model (Thrun, Burgard and Fox,
*Probabilistic Robotics*, table 5.6, ``sample_motion_model_odometry``) run forwards.

Each true step from ``true_prev`` to ``true_now`` is split into a rotation ``rot1``
towards the direction of travel, a translation ``trans`` and a final rotation ``rot2``.
Each part gets zero-mean Gaussian noise with variance

    rot1:  a1 rot1^2 + a2 trans^2
    trans: a3 trans^2 + a4 (rot1^2 + rot2^2)
    rot2:  a1 rot2^2 + a2 trans^2

and the noisy parts are integrated into the odometry pose, which therefore drifts
away from the truth. A systematic wheel ``slip`` scales every measured part by
``1 + slip`` (wheels that turn more than the robot moves). The noise is per step, so
drift depends on how often ``update`` is called: call it at the odometry rate the
localisation expects (e.g. every 0.05-0.1 s of sim time).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Pose = Sequence[float]  # (x, y, yaw)

DEFAULT_ALPHAS = (0.05, 0.01, 0.05, 0.01)
# Below this translation (m) a step is a pure rotation: its direction is undefined.
_MIN_TRANS = 1e-9


def wrap_angle(a: float) -> float:
    """Angle in [-pi, pi)."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def decompose(prev: Pose, now: Pose) -> tuple[float, float, float]:
    """``(rot1, trans, rot2)`` taking ``prev`` to ``now``; ``trans < 0`` for a step
    backwards, so that reversing does not read as two half turns."""
    dx, dy = now[0] - prev[0], now[1] - prev[1]
    trans = math.hypot(dx, dy)
    rot1 = wrap_angle(math.atan2(dy, dx) - prev[2]) if trans > _MIN_TRANS else 0.0
    if abs(rot1) > math.pi / 2:
        rot1, trans = wrap_angle(rot1 + math.pi), -trans
    rot2 = wrap_angle(now[2] - prev[2] - rot1)
    return rot1, trans, rot2


class Odometry:
    """Drifting odometry pose in the ``odom`` frame, starting at ``start_pose``.

    ``alphas = (a1, a2, a3, a4)`` as in the module docstring (all 0 and ``slip = 0``:
    the odometry is exact). ``pose`` is ``(x, y, yaw)``; ``v, w`` the twist of the last
    update (0 until an update was given ``dt``).
    """

    def __init__(
        self,
        start_pose: Pose = (0.0, 0.0, 0.0),
        alphas: Sequence[float] = DEFAULT_ALPHAS,
        slip: float = 0.0,
        rng: np.random.Generator | int | None = None,
    ):
        if len(alphas) != 4 or any(not (a >= 0 and math.isfinite(a)) for a in alphas):
            raise ValueError(f"odometry alphas must be four finite numbers >= 0, got {alphas}")
        if not (-1.0 < slip < 1.0):
            raise ValueError(f"odometry slip must be in (-1, 1), got {slip}")
        self.alphas = tuple(float(a) for a in alphas)
        self.slip = float(slip)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.pose = np.array([start_pose[0], start_pose[1], wrap_angle(start_pose[2])], float)
        self.v = 0.0
        self.w = 0.0

    def update(self, true_prev: Pose, true_now: Pose, dt: float | None = None) -> np.ndarray:
        """Integrate one true step into the odometry pose; returns a copy of it.

        ``dt`` (seconds), if given, sets the reported twist ``v, w``.
        """
        rot1, trans, rot2 = decompose(true_prev, true_now)
        a1, a2, a3, a4 = self.alphas
        scale = 1.0 + self.slip
        rot1_m = scale * rot1 - self._noise(a1 * rot1**2 + a2 * trans**2)
        trans_m = scale * trans - self._noise(a3 * trans**2 + a4 * (rot1**2 + rot2**2))
        rot2_m = scale * rot2 - self._noise(a1 * rot2**2 + a2 * trans**2)
        x, y, yaw = self.pose
        heading = yaw + rot1_m
        self.pose = np.array([
            x + trans_m * math.cos(heading),
            y + trans_m * math.sin(heading),
            wrap_angle(heading + rot2_m),
        ])
        if dt is not None and dt > 0:
            self.v, self.w = trans_m / dt, (rot1_m + rot2_m) / dt
        return self.pose.copy()

    def reset(self, pose: Pose) -> None:
        """Put the odometry pose at ``pose`` (e.g. a new odom frame) and zero the twist."""
        self.pose = np.array([pose[0], pose[1], wrap_angle(pose[2])], float)
        self.v = self.w = 0.0

    def _noise(self, variance: float) -> float:
        return float(self.rng.normal(0.0, math.sqrt(variance))) if variance > 0 else 0.0

    def to_message(self, t: float) -> dict:
        """Shaped like ROS ``nav_msgs/Odometry``, with planar pose and twist."""
        x, y, yaw = (float(v) for v in self.pose)
        return {
            "header": {"stamp": float(t), "frame_id": "odom"},
            "child_frame_id": "base_footprint",
            "pose": {"x": x, "y": y, "yaw": yaw},
            "twist": {"v": float(self.v), "w": float(self.w)},
        }
