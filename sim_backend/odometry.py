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

Before the noise, the systematic errors of a differential drive (Borenstein and Feng,
"Measurement and correction of systematic odometry errors in mobile robots", IEEE
Trans. Robotics and Automation 12(6), 1996): the true step is turned into the travel
of each wheel on the *true* geometry, and read back on the *nominal* one. Each wheel's
effective radius differs from the nominal by ``wheel_radius_error`` (relative: the
encoders then read ``1 / (1 + e)`` of its travel), the true track differs by
``track_error`` (relative), and in turns the wheels scrub: the body turns less than the
wheel difference says, by the fraction ``turn_slip * |w|`` (``w`` in rad/s). A straight
drive on unequal wheels therefore reads as a curve, and every turn reads too large or
too small: the two errors that make odometry drift in one direction rather than
wander.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from eva_missions.geometry import wrap_angle

Pose = Sequence[float]  # (x, y, yaw)

DEFAULT_ALPHAS = (0.05, 0.01, 0.05, 0.01)
# TurtleBot3 Waffle Pi nominal geometry (ROBOTIS turtlebot3 description and firmware:
# wheel radius 0.033 m, wheel separation 0.287 m).
NOMINAL_TRACK = 0.287
# Spread over robot units of the systematic errors drawn for a world's ``standard``
# odometry (docs/simulator.md): standard deviations, relative.
UNIT_WHEEL_RADIUS_STD = 0.002
UNIT_TRACK_STD = 0.01
UNIT_TURN_SLIP = 0.02  # per rad/s of angular speed
# Odometry step assumed for the turn slip when ``update`` is not told ``dt`` (the
# simulator's physics step).
DEFAULT_STEP_S = 0.05
SPEC_KEYS = ("preset", "alphas", "slip", "wheel_radius_error", "track_error", "turn_slip")
# Below this translation (m) a step is a pure rotation: its direction is undefined.
_MIN_TRANS = 1e-9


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

    ``alphas = (a1, a2, a3, a4)`` as in the module docstring (all 0, ``slip = 0`` and
    no systematic errors: the odometry is exact). ``wheel_radius_error`` is ``(left,
    right)``, ``track_error`` and ``turn_slip`` as in the module docstring (all 0 by
    default). ``pose`` is ``(x, y, yaw)``; ``v, w`` the twist of the last update (0 until
    an update was given ``dt``).
    """

    def __init__(
        self,
        start_pose: Pose = (0.0, 0.0, 0.0),
        alphas: Sequence[float] = DEFAULT_ALPHAS,
        slip: float = 0.0,
        rng: np.random.Generator | int | None = None,
        wheel_radius_error: Sequence[float] = (0.0, 0.0),
        track_error: float = 0.0,
        turn_slip: float = 0.0,
    ):
        if len(alphas) != 4 or any(not (a >= 0 and math.isfinite(a)) for a in alphas):
            raise ValueError(f"odometry alphas must be four finite numbers >= 0, got {alphas}")
        if not (-1.0 < slip < 1.0):
            raise ValueError(f"odometry slip must be in (-1, 1), got {slip}")
        if len(wheel_radius_error) != 2 or any(not (-0.5 < e < 0.5) for e in wheel_radius_error):
            raise ValueError(
                "odometry wheel_radius_error must be [left, right] in (-0.5, 0.5), "
                f"got {list(wheel_radius_error)}"
            )
        if not -0.5 < track_error < 0.5:
            raise ValueError(f"odometry track_error must be in (-0.5, 0.5), got {track_error}")
        if not 0.0 <= turn_slip < 0.5:
            raise ValueError(f"odometry turn_slip must be in [0, 0.5) s/rad, got {turn_slip}")
        self.wheel_radius_error = (float(wheel_radius_error[0]), float(wheel_radius_error[1]))
        self.track_error = float(track_error)
        self.turn_slip = float(turn_slip)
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
        rot1, trans, rot2 = self._systematic(rot1, trans, rot2, dt or DEFAULT_STEP_S)
        a1, a2, a3, a4 = self.alphas
        scale = 1.0 + self.slip
        rot1_m = scale * rot1 - self._noise(a1 * rot1**2 + a2 * trans**2)
        trans_m = scale * trans - self._noise(a3 * trans**2 + a4 * (rot1**2 + rot2**2))
        rot2_m = scale * rot2 - self._noise(a1 * rot2**2 + a2 * trans**2)
        x, y, yaw = self.pose
        heading = yaw + rot1_m
        self.pose = np.array(
            [
                x + trans_m * math.cos(heading),
                y + trans_m * math.sin(heading),
                wrap_angle(heading + rot2_m),
            ]
        )
        if dt is not None and dt > 0:
            self.v, self.w = trans_m / dt, (rot1_m + rot2_m) / dt
        return self.pose.copy()

    def _systematic(
        self, rot1: float, trans: float, rot2: float, dt: float
    ) -> tuple[float, float, float]:
        """The step as the encoders report it, read on the nominal geometry."""
        (e_left, e_right), e_track = self.wheel_radius_error, self.track_error
        if not (e_left or e_right or e_track or self.turn_slip):
            return rot1, trans, rot2
        turn = rot1 + rot2
        # The wheels turn more than the body: the body loses turn_slip * |w| of it.
        wheel_turn = turn / max(1.0 - self.turn_slip * abs(turn) / dt, 0.5)
        half_track = NOMINAL_TRACK * (1.0 + e_track) / 2
        left = (trans - wheel_turn * half_track) / (1.0 + e_left)
        right = (trans + wheel_turn * half_track) / (1.0 + e_right)
        trans_m = (left + right) / 2
        turn_m = (right - left) / NOMINAL_TRACK
        # Split the read turn as the true one was split (half and half for a straight
        # step, where unequal wheels add a turn that has no true counterpart).
        share = rot1 / turn if abs(turn) > 1e-12 else 0.5
        return share * turn_m, trans_m, (1.0 - share) * turn_m

    @classmethod
    def from_spec(
        cls, start_pose: Pose, spec: dict, rng: np.random.Generator | int | None = None
    ) -> Odometry:
        """Odometry from a world file's ``odometry:`` mapping (``SPEC_KEYS``).

        ``preset: standard`` (the default) draws this robot's wheel-radius and track
        errors from ``rng`` (spread ``UNIT_*``) and has turn slip ``UNIT_TURN_SLIP``;
        ``preset: ideal`` has none. Explicit keys override either.
        """
        rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        preset = spec.get("preset", "standard")
        if preset not in ("standard", "ideal"):
            raise ValueError(f"odometry preset must be 'standard' or 'ideal', got {preset!r}")
        args: dict = {}
        if preset == "standard":
            args = {
                "wheel_radius_error": tuple(rng.normal(0.0, UNIT_WHEEL_RADIUS_STD, 2)),
                "track_error": float(rng.normal(0.0, UNIT_TRACK_STD)),
                "turn_slip": UNIT_TURN_SLIP,
            }
        for key in SPEC_KEYS[1:]:
            if key in spec:
                value = spec[key]
                args[key] = (
                    tuple(float(v) for v in value)
                    if key in ("alphas", "wheel_radius_error")
                    else float(value)
                )
        return cls(start_pose, rng=rng, **args)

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
