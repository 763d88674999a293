"""Typed messages of the backend protocol, and their one vocabulary of states and reasons.

Every message a backend sends is one of these models; ``to_wire()`` gives the JSON object
that goes on Zenoh (``eva_missions.protocol.encode`` stamps the schema version in).
Drivers build them; the server encodes them. ``docs/protocol.md`` documents every field.
"""

from __future__ import annotations

import base64
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

# Goal states, as in ROS 2's action_msgs/GoalStatus (one spelling: ``canceled``); the
# protocol module defines them for both sides, this one re-exports them for drivers.
from eva_missions.protocol import (
    ABORTED,
    ACCEPTED,
    CANCELED,
    EXECUTING,
    SUCCEEDED,
    TERMINAL_STATES,
    GoalFeedback,
    GoalReply,
    GoalResult,
    GoalState,
    LocalisationWire,
    MapWire,
    PoseWire,
    TwistWire,
)

__all__ = [
    "ABORTED",
    "ACCEPTED",
    "CANCELED",
    "EXECUTING",
    "SUCCEEDED",
    "TERMINAL_STATES",
    "BatteryState",
    "Detector",
    "Frame",
    "GasReading",
    "GoalFeedback",
    "GoalRecord",
    "GoalReply",
    "GoalResult",
    "GoalState",
    "Localisation",
    "MapMessage",
    "PlanLength",
    "Pose",
    "Progress",
    "Reason",
    "RobotInfo",
    "Scan",
    "SiteGas",
    "Twist",
]


class Reason:
    """Why a goal was rejected or ended without success (``result.reason``)."""

    INVALID_GOAL = "invalid_goal"  # malformed, off the map, in a wall or in unknown space
    UNREACHABLE = "unreachable"  # no path, or the robot's planner gave up
    BLOCKED = "blocked"  # something stands in the way and recoveries did not clear it
    PREEMPTED = "preempted"  # a newer motion goal replaced this one
    CANCELED = "canceled"  # the executive asked
    TELEOP = "teleop"  # the operator took over
    EXECUTIVE_LOST = "executive_lost"  # the owning executive disappeared (dead-man)
    UNSUPPORTED = "unsupported"  # this robot does not have what the goal needs
    UNKNOWN_ACTION = "unknown_action"
    DUPLICATE_GOAL = "duplicate_goal"
    NO_DOCK = "no_dock"
    NOT_AT_DOCK = "not_at_dock"
    NOT_ON_CIRCLE = "not_on_circle"
    DRIVER_ERROR = "driver_error"  # the driver failed in a way it could not name
    COLLISION_AHEAD = "collision_ahead"  # a spin or back-up would have hit something
    TIMEOUT = "timeout"  # a recovery behaviour ran out of time
    BACKEND_SHUTDOWN = "backend_shutdown"  # the backend stopped while the goal ran


def _r(value: float, digits: int = 4) -> float:
    return round(float(value), digits)


@dataclass(frozen=True)
class Pose:
    """An estimated pose in the map frame, with its 3x3 (x, y, yaw) covariance."""

    t: float
    x: float
    y: float
    yaw: float
    cov: tuple[float, ...] = (1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4)

    @property
    def xyyaw(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.yaw)

    @property
    def std(self) -> float:
        """Position standard deviation (m): the larger of x and y."""
        return math.sqrt(max(self.cov[0], self.cov[4], 0.0))

    def to_wire(self) -> PoseWire:
        return {
            "t": _r(self.t, 6),
            "x": _r(self.x),
            "y": _r(self.y),
            "yaw": _r(self.yaw),
            "cov": [_r(c, 6) for c in self.cov],
        }


@dataclass(frozen=True)
class Twist:
    linear: float = 0.0
    angular: float = 0.0

    def to_wire(self) -> TwistWire:
        return {"linear": _r(self.linear), "angular": _r(self.angular)}


@dataclass(frozen=True)
class Localisation:
    """How sure the robot is of its pose: particle spread (m), whether it has diverged,
    and how many times it has since the driver started (each episode counted where the
    localisation runs, so that one between two state reads still shows; 0 for a driver
    that does not count)."""

    spread: float = 0.0
    diverged: bool = False
    divergences: int = 0

    def to_wire(self) -> LocalisationWire:
        return {
            "spread": _r(self.spread),
            "diverged": bool(self.diverged),
            "divergences": int(self.divergences),
        }


@dataclass(frozen=True)
class Scan:
    """One LiDAR scan (like ``sensor_msgs/LaserScan``) and the pose it was taken from.

    ``ranges`` has ``inf`` for no return; ``pose_std`` and ``angular_speed`` (rad/s) tell
    perception whether the scan may be integrated.
    """

    t: float
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: npt.NDArray[np.float64]
    pose: tuple[float, float, float]
    pose_std: float = 0.0
    angular_speed: float = 0.0

    @property
    def angle_max(self) -> float:
        return self.angle_min + self.angle_increment * (len(self.ranges) - 1)

    def to_wire(self) -> dict[str, Any]:
        finite = np.isfinite(self.ranges)
        values = np.round(np.where(finite, self.ranges, -1.0).astype(float), 4).tolist()
        return {
            "t": _r(self.t, 6),
            "angle_min": float(self.angle_min),
            "angle_max": float(self.angle_max),
            "angle_increment": float(self.angle_increment),
            "range_min": float(self.range_min),
            "range_max": float(self.range_max),
            "ranges": [v if v >= 0.0 else None for v in values],
            "pose": [_r(v) for v in self.pose],
        }


@dataclass(frozen=True)
class GasReading:
    """The robot's own detector. ``unit`` says honestly what ``level`` is."""

    t: float
    level: float
    x: float
    y: float
    unit: str = "%LEL"

    def to_wire(self) -> dict[str, Any]:
        return {
            "t": _r(self.t, 6),
            "level": _r(self.level, 3),
            "x": _r(self.x),
            "y": _r(self.y),
            "unit": self.unit,
        }


@dataclass(frozen=True)
class BatteryState:
    t: float
    level: float  # 0..1
    charging: bool = False

    def to_wire(self) -> dict[str, Any]:
        return {"t": _r(self.t, 6), "level": _r(self.level), "charging": bool(self.charging)}


@dataclass(frozen=True)
class SiteGas:
    """A mounted detector of the platform (``eva/site/gas/<id>``)."""

    t: float
    id: str
    position: tuple[float, float]
    level: float

    def to_wire(self) -> dict[str, Any]:
        return {
            "t": _r(self.t, 6),
            "id": self.id,
            "position": list(self.position),
            "level": _r(self.level, 3),
        }


@dataclass(frozen=True)
class Frame:
    """A camera image: PNG bytes and what the skill needs to turn columns into bearings."""

    t: float
    png: bytes
    width: int
    height: int
    hfov_deg: float
    pose: tuple[float, float, float]

    def meta(self) -> dict[str, Any]:
        return {
            "t": _r(self.t, 6),
            "pose": [_r(v) for v in self.pose],
            "width": self.width,
            "height": self.height,
            "hfov_deg": self.hfov_deg,
        }


@dataclass(frozen=True)
class MapMessage:
    """The occupancy map on the wire: a PNG of the map_server image (0 occupied, 254
    free, 205 unknown; row 0 at the top, as in the .pgm), base64 in JSON."""

    resolution: float
    origin: tuple[float, float, float]
    width: int
    height: int
    png: bytes

    def to_wire(self) -> MapWire:
        return {
            "resolution": self.resolution,
            "origin": list(self.origin),
            "width": self.width,
            "height": self.height,
            "encoding": "png",
            "data": base64.b64encode(self.png).decode("ascii"),
        }


@dataclass(frozen=True)
class Detector:
    id: str
    position: tuple[float, float]


@dataclass(frozen=True)
class RobotInfo:
    """What a driver says about its robot and site (no hidden truth)."""

    world: str
    start: tuple[float, float, float] | None = None
    dock: tuple[float, float, float] | None = None
    gas_detectors: tuple[Detector, ...] = ()


@dataclass(frozen=True)
class PlanLength:
    """The answer of ``srv/plan``: can the robot's planner reach a point, and how far is
    it along the path it would take from the estimated pose (metres; None when not
    reachable). ``reason`` is a :class:`Reason` (``invalid_goal``, ``unreachable``,
    ``unsupported``) when not reachable, ``blocked`` when reachable on the map but only
    dynamic obstacles block it now (``length`` is then the map route's); ``message``
    says why in words."""

    reachable: bool
    length: float | None = None
    reason: str | None = None
    message: str | None = None

    def to_wire(self) -> dict[str, Any]:
        wire: dict[str, Any] = {
            "reachable": self.reachable,
            "length": None if self.length is None else round(float(self.length), 3),
        }
        if self.reason is not None:
            wire["reason"] = str(self.reason)
        if self.message:
            wire["message"] = self.message
        return wire


@dataclass
class Progress:
    """A motion goal's state as a driver reports it; ``result`` only once terminal."""

    status: str = EXECUTING
    feedback: GoalFeedback = field(default_factory=lambda: GoalFeedback())
    result: GoalResult = field(default_factory=lambda: GoalResult())

    @property
    def done(self) -> bool:
        return self.status in TERMINAL_STATES


@dataclass
class GoalRecord:
    """A goal as the server keeps it (``goals`` of the snapshot, ``action/<a>/result``)."""

    goal_id: str
    action: str
    owner: str | None
    status: str
    started: float
    feedback: GoalFeedback = field(default_factory=lambda: GoalFeedback())
    result: GoalResult = field(default_factory=lambda: GoalResult())
    ended: float | None = None
    plan: list[list[float]] | None = None  # decimated (eva_backend.plans), if the driver has one
    plan_rev: int = 0  # counts the plan's changes

    def to_wire(self, plan: bool = True) -> GoalState:
        """The record on the wire; its feedback has ``plan_rev`` once there is a plan, and
        the plan itself unless ``plan`` is false (the snapshot: it stays small)."""
        feedback = self.feedback
        if self.plan is not None:
            feedback = feedback.copy()
            feedback["plan_rev"] = self.plan_rev
            if plan:
                feedback["plan"] = self.plan
        return {
            "action": self.action,
            "status": self.status,
            "feedback": feedback,
            "result": self.result,
        }
