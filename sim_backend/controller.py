"""Local controller: regulated pure pursuit with rotate-in-place and a collision horizon.

Per step (see :meth:`PurePursuit.compute`):

1. Project the robot on the path (searching forward from the last projection, so an
   S-shaped path is never short-cut) and pick a carrot one lookahead distance ahead.
2. Heading error to the carrot above ``rotate_angle``: rotate in place toward it, down
   to ``rotate_stop_angle`` (hysteresis: no slow, tight arcs right after a turn).
3. Otherwise pure pursuit (curvature ``2 y / d^2`` in the robot frame), with the speed
   regulated down for tight curvature, for closeness to obstacles (``costmap.distance``)
   and on the final approach.
4. Simulate the command forward (``horizon`` seconds, never past the carrot) and check
   the padded footprint at each sample. If it would collide, try shorter lookaheads
   (tracking the path more tightly), then rotating toward the path, then stop and
   report ``blocked``.

Commands stay within the robot's limits. Acceleration is limited (optional); braking is
not, so a stop takes effect on the step it is issued.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from eva_missions.geometry import wrap_angle
from eva_missions.robot import WAFFLE_PI, RobotSpec
from sim_backend.costmap import LETHAL, Costmap
from sim_backend.kinematics import hold_twist

Pose = Sequence[float]


@dataclass(frozen=True)
class ControllerParams:
    """Controller tuning; distances in m, speeds in m/s and rad/s, times in s."""

    lookahead_time: float = 1.2  # lookahead = speed * time, clamped to the next two
    min_lookahead: float = 0.25
    max_lookahead: float = 0.6
    rotate_angle: float = 0.785  # rotate in place above this heading error ...
    rotate_stop_angle: float = 0.2  # ... and keep rotating down to this one
    rotate_gain: float = 2.5
    min_rotate_speed: float = 0.25
    max_rotate_speed: float = 1.5
    regulated_radius: float = 0.9  # slow down on curves tighter than this
    min_speed: float = 0.04
    proximity_distance: float = 0.35  # slow down closer than this to an obstacle
    proximity_min_scale: float = 0.5
    approach_distance: float = 0.5
    min_approach_speed: float = 0.05
    horizon: float = 1.0  # forward collision check
    padding: float = 0.01  # safety margin on the footprint for the forward check
    max_linear_accel: float | None = 2.5
    max_angular_accel: float | None = 3.2
    search_window: float = 1.0  # how far ahead along the path the projection may jump


@dataclass(frozen=True)
class Command:
    """A controller output: velocities, and what the controller is doing.

    ``mode`` is ``"drive"``, ``"rotate"`` (in place) or ``"blocked"`` (no safe command
    found; the command is a stop).
    """

    v: float
    w: float
    mode: str


class PurePursuit:
    """Regulated pure pursuit over one path at a time (``set_path``)."""

    def __init__(
        self, costmap: Costmap, robot: RobotSpec = WAFFLE_PI, params: ControllerParams | None = None
    ) -> None:
        self.costmap = costmap
        self.robot = robot
        self.params = params or ControllerParams()
        self.path = np.zeros((0, 2))
        self._arc = np.zeros(0)
        self._cells = np.zeros(0, dtype=np.intp)  # flat costmap index of each path point
        self._index = 0
        self._last = (0.0, 0.0)
        self._turning = False  # rotating in place toward the path (hysteresis)

    # -- path bookkeeping ----------------------------------------------------------------
    def set_path(self, path: np.ndarray) -> None:
        """Follow a new path (``(N, 2)``) from its start; resets the projection."""
        self.path = np.asarray(path, dtype=float).reshape(-1, 2)
        seg = np.hypot(*np.diff(self.path, axis=0).T) if len(self.path) > 1 else np.zeros(0)
        self._arc = np.concatenate([[0.0], np.cumsum(seg)])
        self._cells = self._flat_cells(self.path)
        self._index = 0

    def _flat_cells(self, pts: np.ndarray) -> np.ndarray:
        """Flat indices into the costmap's grids of the cells holding ``pts`` (clipped on
        the map: a path never leaves it, as it is planned on it)."""
        ix, iy = self.costmap.map.world_to_cell(pts[:, 0], pts[:, 1])
        ny, nx = self.costmap.shape
        return np.clip(iy, 0, ny - 1) * nx + np.clip(ix, 0, nx - 1)

    def reset(self) -> None:
        """Forget the last command (acceleration limits start again from rest)."""
        self._last = (0.0, 0.0)
        self._turning = False

    def project(self, pose: Pose) -> int:
        """Index of the path point nearest the robot, searched forward from the last one."""
        if len(self.path) == 0:
            return 0
        hi = int(np.searchsorted(self._arc, self._arc[self._index] + self.params.search_window))
        hi = min(max(hi, self._index + 1), len(self.path))
        ahead = self.path[self._index : hi]
        d = np.hypot(ahead[:, 0] - pose[0], ahead[:, 1] - pose[1])
        self._index += int(np.argmin(d))
        return self._index

    def remaining(self, pose: Pose) -> float:
        """Path length from the robot's projection to the end, plus the gap to the path."""
        if len(self.path) == 0:
            return 0.0
        i = self._index
        gap = math.hypot(self.path[i, 0] - pose[0], self.path[i, 1] - pose[1])
        return float(self._arc[-1] - self._arc[i]) + gap

    def lateral_error(self, pose: Pose) -> float:
        """Distance from the robot to its projection on the path."""
        if len(self.path) == 0:
            return 0.0
        p = self.path[self._index]
        return math.hypot(p[0] - pose[0], p[1] - pose[1])

    def blocked_ahead(self, pose: Pose, distance: float = 2.0) -> bool:
        """True when the dynamic layer has made the path lethal within ``distance`` ahead.

        Points lethal in the static layer too are not a new blockage, and neither is the
        lethal stretch the robot may be leaving at the path's start (it stood too close
        to an obstacle when the path was planned).
        """
        if len(self.path) == 0:
            return False
        i = self._index
        j = int(np.searchsorted(self._arc, self._arc[i] + distance)) + 1
        cells = self._cells[i:j]
        lethal = self.costmap.cost.ravel()[cells] >= LETHAL
        new = lethal & (self.costmap.static_cost.ravel()[cells] < LETHAL)
        if lethal.all():
            return bool(new.any())
        return bool(new[int(np.argmin(lethal)) :].any())

    def remaining_path(self, pose: Pose) -> np.ndarray:
        """The robot's position followed by the path from its projection on."""
        return np.vstack([np.asarray(pose[:2], dtype=float)[None], self.path[self._index :]])

    # -- control -------------------------------------------------------------------------
    def compute(self, pose: Pose, dt: float) -> Command:
        """The command for this step (see the module docstring)."""
        if len(self.path) == 0:
            return self._emit(Command(0.0, 0.0, "blocked"), dt)
        self.project(pose)
        lookahead = self._lookahead()
        for scale in (1.0, 0.7, 0.45):
            carrot = self._carrot(max(lookahead * scale, 0.6 * self.params.min_lookahead))
            cmd = self._pursue(pose, carrot)
            if cmd.mode == "rotate" or self._arc_is_free(pose, cmd, carrot):
                break
        else:
            cmd = self._rotate_toward(pose, self._carrot(self.params.min_lookahead))
        if cmd.mode == "rotate" and not self._rotation_is_free(pose, cmd.w):
            cmd = Command(0.0, 0.0, "blocked")
        self._turning = cmd.mode == "rotate"
        return self._emit(cmd, dt)

    def rotate_to(self, pose: Pose, yaw: float, dt: float) -> Command:
        """Rotate in place toward ``yaw`` (collision-checked); mode ``"blocked"`` if not."""
        err = wrap_angle(yaw - pose[2])
        w = self._rotate_speed(err, dt)
        cmd = Command(0.0, w, "rotate")
        if not self._rotation_is_free(pose, w):
            cmd = Command(0.0, 0.0, "blocked")
        return self._emit(cmd, dt)

    # -- internals -----------------------------------------------------------------------
    def _lookahead(self) -> float:
        p = self.params
        return min(max(abs(self._last[0]) * p.lookahead_time, p.min_lookahead), p.max_lookahead)

    def _carrot(self, lookahead: float) -> np.ndarray:
        """Path point ``lookahead`` metres of arc ahead of the projection (or the end)."""
        s = self._arc[self._index] + lookahead
        if s >= self._arc[-1]:
            return self.path[-1]
        return np.array([np.interp(s, self._arc, self.path[:, k]) for k in (0, 1)])

    def _pursue(self, pose: Pose, carrot: np.ndarray) -> Command:
        lx, ly = _to_robot(pose, carrot)
        limit = self.params.rotate_stop_angle if self._turning else self.params.rotate_angle
        if abs(math.atan2(ly, lx)) > limit:
            return self._rotate_toward(pose, carrot)
        d2 = max(lx * lx + ly * ly, 1e-9)
        curvature = 2.0 * ly / d2
        v = self._regulated_speed(pose, curvature)
        w = v * curvature
        if abs(w) > self.robot.max_angular:
            v *= self.robot.max_angular / abs(w)
            w = math.copysign(self.robot.max_angular, w)
        return Command(v, w, "drive")

    def _regulated_speed(self, pose: Pose, curvature: float) -> float:
        p = self.params
        v = self.robot.max_linear
        radius = 1.0 / abs(curvature) if curvature else math.inf
        if radius < p.regulated_radius:
            v *= radius / p.regulated_radius
        clearance = self.costmap.distance_at(pose[0], pose[1])
        if clearance < p.proximity_distance:
            v *= max(clearance / p.proximity_distance, p.proximity_min_scale)
        v = max(v, p.min_speed)
        remaining = self.remaining(pose)
        if remaining < p.approach_distance:
            approach = self.robot.max_linear * remaining / p.approach_distance
            v = min(v, max(approach, p.min_approach_speed))
        return min(v, self.robot.max_linear)

    def _rotate_toward(self, pose: Pose, target: np.ndarray) -> Command:
        lx, ly = _to_robot(pose, target)
        return Command(0.0, self._rotate_speed(math.atan2(ly, lx), None), "rotate")

    def _rotate_speed(self, err: float, dt: float | None) -> float:
        p = self.params
        w = min(max(abs(err) * p.rotate_gain, p.min_rotate_speed), p.max_rotate_speed)
        w = min(w, self.robot.max_angular)
        if dt:  # do not overshoot the target in one step
            w = min(w, abs(err) / dt)
        return math.copysign(w, err)

    def _arc_is_free(self, pose: Pose, cmd: Command, carrot: np.ndarray) -> bool:
        """Forward-simulate ``cmd`` up to the horizon or the carrot; padded footprint."""
        if cmd.v <= 0.0:
            return True
        reach = math.hypot(carrot[0] - pose[0], carrot[1] - pose[1])
        t_end = min(self.params.horizon, max(reach, 0.05) / cmd.v)
        n = max(2, int(math.ceil(max(cmd.v * t_end / 0.04, abs(cmd.w) * t_end / 0.1))))
        times = np.arange(1, n + 1) * (t_end / n)
        times[-1] = t_end  # as np.linspace: the end exactly
        return not self._collides(pose, _arc_poses(pose, cmd.v, cmd.w, times))

    def _rotation_is_free(self, pose: Pose, w: float) -> bool:
        """Check the footprint over the next 0.5 s of turning (about 0.75 rad at most)."""
        poses = np.empty((7, 3))
        poses[:, 0], poses[:, 1] = pose[0], pose[1]
        sweep = np.arange(1, 8) * (w * 0.5 / 7)
        sweep[-1] = w * 0.5  # as np.linspace: the end exactly
        poses[:, 2] = pose[2] + sweep
        return not self._collides(pose, poses)

    def _collides(self, pose: Pose, poses: np.ndarray) -> bool:
        """Padded check; without padding if the robot already overlaps the padding.

        Otherwise a robot nudged within ``padding`` of a wall could never move again.
        """
        padding = self.params.padding
        both = np.empty((len(poses) + 1, 3))
        both[0], both[1:] = pose[:3], poses
        hits = self.costmap.footprints_collide(both, padding)
        if padding and hits[0]:
            return bool(self.costmap.footprints_collide(poses).any())
        return bool(hits[1:].any())

    def _emit(self, cmd: Command, dt: float) -> Command:
        """Apply the robot's limits and acceleration limits (speeding up only)."""
        v = max(-self.robot.max_linear, min(self.robot.max_linear, cmd.v))
        w = max(-self.robot.max_angular, min(self.robot.max_angular, cmd.w))
        v = _limit_rise(self._last[0], v, self.params.max_linear_accel, dt)
        w = _limit_rise(self._last[1], w, self.params.max_angular_accel, dt)
        self._last = (v, w)
        return Command(v, w, cmd.mode)


def _limit_rise(last: float, target: float, accel: float | None, dt: float) -> float:
    """Limit how fast |speed| grows; slowing down (or reversing through 0) is free."""
    if accel is None or dt <= 0 or abs(target) <= abs(last) and last * target >= 0:
        return target
    base = last if last * target > 0 else 0.0
    step = accel * dt
    return max(min(target, base + step), base - step)


def _to_robot(pose: Pose, point: np.ndarray) -> tuple[float, float]:
    dx, dy = float(point[0]) - pose[0], float(point[1]) - pose[1]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return c * dx + s * dy, -s * dx + c * dy


def _arc_poses(pose: Pose, v: float, w: float, times: np.ndarray) -> np.ndarray:
    """Poses ``(n, 3)`` reached by holding ``(v, w)`` from ``pose`` for each of ``times``."""
    out = np.empty((times.size, 3))
    out[:, 0], out[:, 1], out[:, 2] = hold_twist(pose[0], pose[1], pose[2], v, w, times)
    return out
