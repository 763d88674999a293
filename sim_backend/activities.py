"""Backend actions as activities the simulator steps: navigate, recovery, rotate, dock.

An activity owns the robot's motion while it runs; a new motion goal preempts the old
one. ``step`` returns the velocity command and, when finished, the outcome. Cancelling
stops the robot on the same step (the command becomes zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from eva_missions import protocol
from sim_backend.robot import wrap_angle

if TYPE_CHECKING:
    from sim_backend.simulator import Simulation


@dataclass
class Progress:
    cmd: tuple[float, float] = (0.0, 0.0)
    status: str = protocol.EXECUTING
    feedback: dict[str, Any] = field(default_factory=dict)
    result: dict[str, Any] = field(default_factory=dict)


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
        if not isinstance(pose, list) or len(pose) not in (2, 3) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pose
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
        feedback = {
            "distance_remaining": round(nav.distance_remaining, 3),
            "recoveries": nav.recoveries,
            "phase": nav.phase,
        }
        if nav.status == "succeeded":
            return Progress((0.0, 0.0), protocol.SUCCEEDED, feedback, {"pose": list(sim.estimated_pose)})
        if nav.status in ("failed", "cancelled"):
            reason = nav.reason or "unreachable"
            return Progress((0.0, 0.0), protocol.ABORTED, feedback, {"reason": reason})
        return Progress(tuple(nav.cmd), protocol.EXECUTING, feedback)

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
        if nav.status in ("failed", "cancelled"):
            return Progress((0.0, 0.0), protocol.ABORTED, {}, {"reason": nav.reason or "blocked"})
        return Progress(tuple(nav.cmd), protocol.EXECUTING, {"phase": nav.phase})

    def cancel(self, sim: Simulation) -> None:
        sim.navigator.cancel()


class Rotate(Activity):
    """Turn in place by ``angle`` radians (signed) at ``speed`` rad/s; closed loop on the estimate."""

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
        feedback = {"remaining_rad": round(self.remaining, 3)}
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


ACTIVITIES: dict[str, type[Activity]] = {
    cls.name: cls for cls in (Navigate, Recovery, Rotate, Dock)
}
