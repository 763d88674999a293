"""Backend actions as activities the simulator steps: navigate, recovery, rotate, dock,
circle.

An activity owns the robot's motion while it runs; a new motion goal preempts the old
one. ``step`` returns the velocity command and, when finished, the outcome. Cancelling
stops the robot on the same step (the command becomes zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from eva_missions import protocol
from eva_missions.geometry import wrap_angle
from sim_backend.kinematics import hold_twist

if TYPE_CHECKING:
    from sim_backend.simulator import Simulation


@dataclass
class Progress:
    cmd: tuple[float, float] = (0.0, 0.0)
    status: str = protocol.EXECUTING
    feedback: protocol.GoalFeedback = field(default_factory=lambda: protocol.GoalFeedback())
    result: protocol.GoalResult = field(default_factory=lambda: protocol.GoalResult())


class Activity:
    """Base class; subclasses implement ``start`` and ``step``."""

    name = "activity"

    def __init__(self, goal: dict[str, Any]) -> None:
        self.goal = goal

    def start(self, sim: Simulation) -> str | None:
        """Begin; return a rejection reason, or None when accepted."""
        return None

    def step(self, sim: Simulation, dt: float) -> Progress:
        raise NotImplementedError

    def cancel(self, sim: Simulation) -> None:
        """Stop at once; the simulator zeroes the command after this."""


def _number(goal: dict[str, Any], key: str, default: float) -> float:
    value = goal.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"'{key}' must be a number")
    return float(value)


class Navigate(Activity):
    """Drive to ``goal.pose`` ([x, y] or [x, y, yaw]) within ``tolerance``."""

    name = "navigate"

    def start(self, sim: Simulation) -> str | None:
        pose = self.goal.get("pose")
        if (
            not isinstance(pose, list)
            or len(pose) not in (2, 3)
            or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                for v in pose
            )
        ):
            return "invalid_goal"
        try:
            tolerance = _number(self.goal, "tolerance", 0.1)
        except ValueError:
            return "invalid_goal"
        target = (float(pose[0]), float(pose[1]), float(pose[2]) if len(pose) == 3 else None)
        return sim.navigator.start(target, tolerance, sim.estimated_pose)

    def step(self, sim: Simulation, dt: float) -> Progress:
        nav = sim.navigator.step(sim.estimated_pose, sim.t, dt)
        feedback: protocol.GoalFeedback = {
            "distance_remaining": round(nav.distance_remaining, 3),
            "recoveries": nav.recoveries,
            "phase": nav.phase,
        }
        if nav.status == "succeeded":
            return Progress(
                (0.0, 0.0), protocol.SUCCEEDED, feedback, {"pose": list(sim.estimated_pose)}
            )
        if nav.status in ("failed", "canceled"):
            reason = nav.reason or "unreachable"
            return Progress((0.0, 0.0), protocol.ABORTED, feedback, {"reason": reason})
        return Progress(nav.cmd, protocol.EXECUTING, feedback)

    def cancel(self, sim: Simulation) -> None:
        sim.navigator.cancel()


class Recovery(Activity):
    """One recovery behaviour: clear_costmap | spin | back_up | wait."""

    name = "recovery"
    KINDS = ("clear_costmap", "spin", "back_up", "wait")

    def start(self, sim: Simulation) -> str | None:
        kind = self.goal.get("kind")
        if kind not in self.KINDS:
            return "invalid_goal"
        sim.navigator.recovery(kind, sim.estimated_pose, sim.t)
        return None

    def step(self, sim: Simulation, dt: float) -> Progress:
        nav = sim.navigator.step(sim.estimated_pose, sim.t, dt)
        if nav.status == "succeeded":
            return Progress((0.0, 0.0), protocol.SUCCEEDED, {}, {"kind": self.goal["kind"]})
        if nav.status in ("failed", "canceled"):
            return Progress((0.0, 0.0), protocol.ABORTED, {}, {"reason": nav.reason or "blocked"})
        return Progress(nav.cmd, protocol.EXECUTING, {"phase": nav.phase})

    def cancel(self, sim: Simulation) -> None:
        sim.navigator.cancel()


class Rotate(Activity):
    """Turn in place by ``angle`` rad (signed) at ``speed`` rad/s, closed loop on the estimate."""

    name = "rotate"

    def start(self, sim: Simulation) -> str | None:
        try:
            self.remaining = _number(self.goal, "angle", 2 * math.pi)
            self.speed = min(abs(_number(self.goal, "speed", 0.5)), sim.spec.max_angular)
        except ValueError:
            return "invalid_goal"
        if self.speed <= 0:
            return "invalid_goal"
        self.last_yaw = sim.estimated_pose[2]
        return None

    def step(self, sim: Simulation, dt: float) -> Progress:
        yaw = sim.estimated_pose[2]
        self.remaining -= wrap_angle(yaw - self.last_yaw)
        self.last_yaw = yaw
        feedback: protocol.GoalFeedback = {"remaining_rad": round(self.remaining, 3)}
        if abs(self.remaining) < 0.02:
            return Progress((0.0, 0.0), protocol.SUCCEEDED, feedback, {"yaw": yaw})
        w = math.copysign(min(self.speed, max(0.2, abs(self.remaining) * 2.0)), self.remaining)
        return Progress((0.0, w), protocol.EXECUTING, feedback)


class Dock(Activity):
    """Charge while the robot stands on the dock; succeeds when full (``until`` level)."""

    name = "dock"

    def start(self, sim: Simulation) -> str | None:
        if sim.world.dock is None:
            return "no_dock"
        x, y, _ = sim.estimated_pose
        if math.hypot(x - sim.world.dock[0], y - sim.world.dock[1]) > 0.3:
            return "not_at_dock"
        try:
            self.until = min(1.0, _number(self.goal, "until", 1.0))
        except ValueError:
            return "invalid_goal"
        return None

    def step(self, sim: Simulation, dt: float) -> Progress:
        sim.charging = True
        level = sim.battery.level
        if level >= self.until - 1e-6:
            sim.charging = False
            return Progress((0.0, 0.0), protocol.SUCCEEDED, {"battery": level}, {"battery": level})
        return Progress((0.0, 0.0), protocol.EXECUTING, {"battery": round(level, 4)})

    def cancel(self, sim: Simulation) -> None:
        sim.charging = False


class Circle(Activity):
    """Drive once around ``center`` on a circle of ``radius`` at ``speed``, closed loop.

    Goal ``{center: [x, y], radius: 0.6, speed: 0.125}``; the robot must already stand
    within 0.4 m of the circle (the ``circle_obstacle`` skill drives it to the start).
    It goes counter-clockwise first, driving forward when it faces that way (else in
    reverse). Each step recomputes, from the estimated pose, the angle around the centre
    and the radial error, and steers toward the tangent plus a radial correction
    (``omega = dir * v / r + k * heading error``).

    Keeping clear: each step the arc ahead (0.05..0.2 m) is checked against the
    navigator's costmap footprint; when it collides the robot tracks the clear radius
    nearest the nominal one, in 2.5 cm steps from ``R_FLOOR`` (it shrinks toward the
    target until the footprint would touch it: between the target and whatever blocks
    the arc) up to ``radius + 0.3`` (it passes outside the blocking object), and comes
    back to the nominal radius once that arc is clear. When no radius clears it, or the
    commanded motion of the next second would collide, or the robot has not moved 3
    degrees around it for 10 s, that direction is blocked: the robot stops and goes back
    the other way (clockwise) until it is blocked there too.

    Succeeds after the swept angles cover a full turn, or when blocked both ways, with
    ``{arc_deg_done, blocked_arcs: [[from_deg, to_deg]] (counter-clockwise, map frame
    angles around the centre), collisions_avoided, max_radius}``.
    """

    name = "circle"
    WIDEN_MAX = 0.3  # m beyond the nominal radius
    WIDEN_STEP = 0.025  # finer than the passages a shrunk circle must find
    R_FLOOR = 0.2  # m: the smallest radius tracked (the costmap keeps the target clear)
    ARC_AHEAD = (0.05, 0.2)  # m of arc checked ahead
    ARC_PADDING = 0.03  # m of footprint margin on the arc ahead
    MOTION_HORIZON_S = 1.0
    MOTION_PADDING = 0.01
    K_RADIAL = 3.0  # 1/m inside atan: heading bias per radial error
    K_HEADING = 2.0  # 1/s
    STALL_S = 10.0
    mark_phi: float  # swept angle at the last sign of progress (set by _begin_direction)
    progress_t: float
    r_track: float  # the radius being tracked now

    def start(self, sim: Simulation) -> str | None:
        center = self.goal.get("center")
        try:
            if not isinstance(center, list) or len(center) != 2:
                raise ValueError("center")
            self.center = (_number({"c": center[0]}, "c", 0.0), _number({"c": center[1]}, "c", 0.0))
            self.radius = _number(self.goal, "radius", 0.6)
            self.speed = min(_number(self.goal, "speed", 0.125), sim.spec.max_linear)
        except ValueError:
            return "invalid_goal"
        if not 0.2 <= self.radius <= 3.0 or self.speed <= 0.0:
            return "invalid_goal"
        x, y, _ = sim.estimated_pose
        if abs(math.hypot(x - self.center[0], y - self.center[1]) - self.radius) > 0.4:
            return "not_on_circle"
        self.start_theta = self.last_theta = self._theta(sim.estimated_pose)
        self.phi = self.phi_min = self.phi_max = 0.0  # swept angle, CCW positive
        self.direction = 0  # set by _begin_direction
        self.stops: list[float] = []  # map-frame angles where a direction was blocked
        self.avoided = 0
        self.max_radius = self.min_radius = self.radius
        self._begin_direction(sim, 1)
        return None

    def step(self, sim: Simulation, dt: float) -> Progress:
        pose = sim.estimated_pose
        theta = self._theta(pose)
        self.phi += wrap_angle(theta - self.last_theta)
        self.last_theta = theta
        if abs(self.phi - self.mark_phi) > 0.05:  # still moving around the circle
            self.mark_phi, self.progress_t = self.phi, sim.t
        self.phi_min, self.phi_max = min(self.phi_min, self.phi), max(self.phi_max, self.phi)
        if self.phi_max - self.phi_min >= 2.0 * math.pi:
            return self._done()
        radius = self._clear_radius(sim, theta)
        cmd = self._track(pose, theta, radius) if radius is not None else None
        stalled = sim.t - self.progress_t > self.STALL_S
        if radius is None or cmd is None or stalled or self._motion_collides(sim, pose, cmd):
            return self._blocked(sim, theta)
        if abs(radius - self.radius) > 1e-6 and abs(self.r_track - self.radius) <= 1e-6:
            self.avoided += 1  # a detour starts: the nominal circle runs into something
        self.r_track = radius
        self.max_radius = max(self.max_radius, radius)
        self.min_radius = min(self.min_radius, radius)
        return Progress(cmd, protocol.EXECUTING, self._feedback())

    # -- internals -----------------------------------------------------------------------
    def _theta(self, pose: tuple[float, float, float] | Any) -> float:
        return math.atan2(pose[1] - self.center[1], pose[0] - self.center[0])

    def _begin_direction(self, sim: Simulation, direction: int) -> None:
        """Go ``direction`` (+1 CCW, -1 CW), forward when facing that tangent."""
        self.direction = direction
        theta = self._theta(sim.estimated_pose)
        tangent = theta + direction * 0.5 * math.pi
        self.drive = 1 if math.cos(sim.estimated_pose[2] - tangent) >= 0.0 else -1
        self.r_track = self.radius
        self.mark_phi, self.progress_t = self.phi, sim.t

    def _candidate_radii(self) -> np.ndarray:
        """Radii to try, nearest the nominal first (outside before inside at a tie)."""
        steps = self.WIDEN_STEP * np.arange(0, int(round(3.0 / self.WIDEN_STEP)) + 1)
        offsets = np.column_stack([steps, -steps]).ravel()[1:]
        radii = self.radius + offsets
        keep = radii >= min(self.R_FLOOR, self.radius) - 1e-9
        keep &= radii <= self.radius + self.WIDEN_MAX + 1e-9
        return radii[keep]

    def _clear_radius(self, sim: Simulation, theta: float) -> float | None:
        """The radius nearest the nominal one (``_candidate_radii``) whose arc ahead is
        clear, or None."""
        radii = self._candidate_radii()
        s = np.linspace(*self.ARC_AHEAD, 7)
        ang = theta + self.direction * s[None, :] / radii[:, None]
        r = np.broadcast_to(radii[:, None], ang.shape)
        poses = np.column_stack(
            [
                (self.center[0] + r * np.cos(ang)).ravel(),
                (self.center[1] + r * np.sin(ang)).ravel(),
                (ang + self.direction * 0.5 * math.pi).ravel(),
            ]
        )
        hits = sim.navigator.costmap.footprints_collide(poses, self.ARC_PADDING)
        clear = ~hits.reshape(ang.shape).any(axis=1)
        return float(radii[int(np.argmax(clear))]) if clear.any() else None

    def _track(
        self, pose: tuple[float, float, float] | Any, theta: float, radius: float
    ) -> tuple[float, float]:
        """(v, omega) toward the tangent of the ``radius`` circle, biased by radial error."""
        d = math.hypot(pose[0] - self.center[0], pose[1] - self.center[1])
        want = theta + self.direction * (0.5 * math.pi + math.atan(self.K_RADIAL * (d - radius)))
        heading = pose[2] + (0.0 if self.drive > 0 else math.pi)
        error = wrap_angle(want - heading)
        v = self.speed * max(0.0, math.cos(error))
        w = self.direction * v / radius + self.K_HEADING * error
        return (self.drive * v, max(-1.0, min(1.0, w)))

    def _motion_collides(
        self, sim: Simulation, pose: tuple[float, float, float] | Any, cmd: tuple[float, float]
    ) -> bool:
        """Would ``cmd`` held for the horizon put the footprint into an obstacle?"""
        t = np.linspace(0.1, self.MOTION_HORIZON_S, 10)
        poses = np.column_stack(hold_twist(pose[0], pose[1], pose[2], cmd[0], cmd[1], t))
        return bool(sim.navigator.costmap.footprints_collide(poses, self.MOTION_PADDING).any())

    def _blocked(self, sim: Simulation, theta: float) -> Progress:
        self.stops.append(theta)
        self.avoided += 1
        if self.direction > 0:
            self._begin_direction(sim, -1)
            return Progress((0.0, 0.0), protocol.EXECUTING, self._feedback())
        return self._done()

    def _feedback(self) -> protocol.GoalFeedback:
        return {
            "arc_deg_done": round(math.degrees(self.phi_max - self.phi_min), 1),
            "radius": round(self.r_track, 3),
            "direction": "ccw" if self.direction > 0 else "cw",
        }

    def _done(self) -> Progress:
        arc = min(2.0 * math.pi, self.phi_max - self.phi_min)
        blocked: list[list[float]] = []
        if arc < 2.0 * math.pi - 1e-6:  # the gap between the two ends of the swept arc
            a = math.degrees(self.start_theta + self.phi_max) % 360.0
            b = math.degrees(self.start_theta + self.phi_min) % 360.0
            blocked.append([round(a, 1), round(b, 1)])
        result: protocol.GoalResult = {
            "arc_deg_done": round(math.degrees(arc), 1),
            "blocked_arcs": blocked,
            "collisions_avoided": self.avoided,
            "max_radius": round(self.max_radius, 3),
            "min_radius": round(self.min_radius, 3),
        }
        return Progress((0.0, 0.0), protocol.SUCCEEDED, self._feedback(), result)


ACTIVITIES: dict[str, type[Activity]] = {
    cls.name: cls for cls in (Navigate, Recovery, Rotate, Dock, Circle)
}
