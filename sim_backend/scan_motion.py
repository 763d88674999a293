"""How the robot moved while a rotating LiDAR took a scan: the beams' times and the
odometry's twist, for de-skewing (the particle filter and the costmap both use it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_backend.kinematics import hold_twist

Frames = tuple[np.ndarray, np.ndarray, np.ndarray]


def to_stamp(
    frames: Frames, x: np.ndarray | float, y: np.ndarray | float
) -> tuple[np.ndarray, np.ndarray]:
    """Points ``(x, y)``, each in the robot frame of its beam (``frames``, from
    :meth:`ScanMotion.beam_frames`), in the robot frame of the scan's stamp."""
    fx, fy, fyaw = frames
    c, s = np.cos(fyaw), np.sin(fyaw)
    return fx + c * x - s * y, fy + s * x + c * y


@dataclass(frozen=True)
class ScanMotion:
    """How the robot moved while a scan was taken.

    ``beam_times[i]`` is when beam ``i`` was taken, in seconds from the scan's stamp
    (``<= 0``: before it); ``v`` (m/s) and ``w`` (rad/s) are the twist odometry measured
    meanwhile, taken as constant over the scan. Only measured quantities: the scanner's
    timing and the robot's odometry.
    """

    beam_times: np.ndarray
    v: float
    w: float

    def beam_frames(self, index: np.ndarray) -> Frames:
        """``(x, y, yaw)`` of the robot when beams ``index`` were taken, in the frame of the
        stamped pose (the constant twist run backwards, as the scan was distorted)."""
        tau = np.asarray(self.beam_times, float)[index]
        return hold_twist(0.0, 0.0, 0.0, self.v, self.w, tau)

    def heading_skew(self, beams: int) -> tuple[float, float]:
        """``(offset, per_beam)``: the heading change at beam ``k`` of a ``beams``-beam scan
        is ``offset + per_beam * k``. Exact for a head that turns at a constant rate (beam
        times linear in the index); the costmap's clearing, which works by angle, uses it."""
        if beams < 2:
            return float(self.w * self.beam_times[0]) if beams else 0.0, 0.0
        first, last = float(self.beam_times[0]), float(self.beam_times[beams - 1])
        return self.w * first, self.w * (last - first) / (beams - 1)
