"""Key expressions and message shapes shared by the executive and every backend.

Keys live under ``eva/<robot>/...``: slash-separated, lower case, no leading slash, so
that they line up with ROS 2 names through a zenoh bridge. Payloads are JSON objects
carrying the schema version ``v``. ``docs/protocol.md`` is the prose version of this
module; keep the two in step.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping
from typing import Any, TypedDict

SCHEMA_VERSION = 1
DEFAULT_ROBOT = "eva"
SITE = "eva/site"

_ROBOT_NAME = re.compile(r"^[a-z][a-z0-9_]{0,31}$")

# Long-running backend actions (ROS 2 action shape: send_goal, feedback, result, cancel).
ACTIONS = ("navigate", "rotate", "recovery", "dock", "circle")
# Request/response services.
SERVICES = ("state", "step", "world_info", "camera/rgb", "camera/ir", "perception", "view_poses")

# Action states, as in ROS 2's action_msgs/GoalStatus.
ACCEPTED, EXECUTING, SUCCEEDED, ABORTED, CANCELED = (
    "accepted",
    "executing",
    "succeeded",
    "aborted",
    "canceled",
)
TERMINAL_STATES = (SUCCEEDED, ABORTED, CANCELED)


def goals_under_way(state: Mapping[str, Any]) -> list[str]:
    """The ids of a backend state's goals that are accepted or executing."""
    goals = state.get("goals") or {}
    return [gid for gid, goal in goals.items() if goal.get("status") in (ACCEPTED, EXECUTING)]


# -- message shapes ---------------------------------------------------------------------
# The JSON objects of docs/protocol.md as the executive reads them and the backend SDK
# writes them (eva_backend.messages builds them). They are TypedDicts: on the wire they
# stay plain JSON objects, byte for byte. ``total=False`` where a key may be missing:
# the executive reads those with a default (an older backend, a robot without a sensor,
# a snapshot before the first ``state``).


class PoseWire(TypedDict):
    """``pose`` of the snapshot and the ``pose`` publication: the estimate and its 3x3
    row-major (x, y, yaw) covariance."""

    t: float
    x: float
    y: float
    yaw: float
    cov: list[float]


class TwistWire(TypedDict):
    """``velocity`` of the snapshot; ``cmd_vel``."""

    linear: float
    angular: float


class LocalisationWire(TypedDict, total=False):
    spread: float
    diverged: bool
    divergences: int  # episodes of lost localisation since the driver started (0: not counted)


class GoalFeedback(TypedDict, total=False):
    """A running goal's ``feedback``: each action sends its own keys (docs/protocol.md,
    Goals); ``phase`` also names what a recovery or a driver's planner is doing."""

    distance_remaining: float  # navigate
    recoveries: int  # navigate
    phase: str  # navigate, recovery
    plan_rev: int  # navigate, where the driver has a planner: counts the plan's changes
    plan: list[list[float]]  # navigate: the plan, [x, y] (action/<name>/result only)
    remaining_rad: float  # rotate
    battery: float  # dock
    charging: bool  # dock (a real robot's charger)
    arc_deg_done: float  # circle
    radius: float  # circle
    direction: str  # circle: "ccw" | "cw"


class GoalResult(TypedDict, total=False):
    """A goal's ``result`` once it ended: ``reason`` (and maybe ``message``) when it did
    not succeed, else what its action reports."""

    reason: str
    message: str
    pose: list[float]  # navigate: [x, y, yaw] where it arrived
    yaw: float  # rotate
    kind: str  # recovery
    battery: float  # dock
    arc_deg_done: float  # circle
    blocked_arcs: list[list[float]]  # circle: [from_deg, to_deg] arcs it could not drive
    collisions_avoided: int  # circle
    max_radius: float  # circle
    min_radius: float  # circle


class GoalState(TypedDict):
    """One goal as the snapshot's ``goals`` holds it."""

    action: str
    status: str
    feedback: GoalFeedback
    result: GoalResult


class GoalReply(TypedDict, total=False):
    """``action/<name>/result``'s answer and the ``action/status`` publication: a goal's
    record with its id; an id never seen has only ``status: "unknown"``."""

    goal_id: str
    action: str
    status: str
    feedback: GoalFeedback
    result: GoalResult


class Snapshot(TypedDict, total=False):
    """``srv/state`` and ``srv/step``'s answer. A backend sends every key (``battery``,
    ``gas`` and ``gas_t`` are None on a robot without them); the executive's copy is
    empty before the first answer, so it reads each with a default."""

    v: int
    t: float
    pose: PoseWire
    velocity: TwistWire
    battery: float | None
    charging: bool
    gas: float | None
    gas_t: float | None
    teleop: bool
    localisation: LocalisationWire
    goals: dict[str, GoalState]


class MapWire(TypedDict):
    """``world_info``'s ``map``: a PNG of the map_server image, base64."""

    resolution: float
    origin: list[float]
    width: int
    height: int
    encoding: str
    data: str


class DetectorWire(TypedDict):
    id: str
    position: list[float]


class WorldInfo(TypedDict, total=False):
    """``srv/world_info``'s answer (empty before the executive connects)."""

    v: int
    world: str
    map: MapWire
    start: list[float] | None
    dock: list[float] | None
    gas_detectors: list[DetectorWire]
    capabilities: list[str]
    lockstep: bool
    t: float


class ProtocolError(ValueError):
    """A message that does not follow this protocol."""


def check_robot_name(name: str) -> str:
    if not _ROBOT_NAME.match(name):
        raise ProtocolError(
            f"robot name '{name}' must be lower case letters, digits and '_', "
            "starting with a letter"
        )
    return name


class Keys:
    """All key expressions of one robot."""

    def __init__(self, robot: str = DEFAULT_ROBOT) -> None:
        self.robot = check_robot_name(robot)
        self.root = f"eva/{robot}"

    def key(self, *parts: str) -> str:
        return "/".join((self.root, *parts))

    # backend side
    @property
    def alive(self) -> str:
        return self.key("backend", "alive")

    def service(self, name: str) -> str:
        return self.key("srv", name)

    def action(self, name: str, part: str) -> str:
        """``part`` is ``send_goal`` | ``cancel`` | ``result`` | ``feedback``."""
        return self.key("action", name, part)

    @property
    def clock(self) -> str:
        return self.key("clock")

    @property
    def pose(self) -> str:
        return self.key("pose")

    @property
    def scan(self) -> str:
        return self.key("scan")

    @property
    def odom(self) -> str:
        return self.key("odom")

    @property
    def gas(self) -> str:
        return self.key("gas")

    @property
    def battery(self) -> str:
        return self.key("battery")

    @property
    def cmd_vel(self) -> str:
        return self.key("cmd_vel")

    @property
    def teleop_takeover(self) -> str:
        return self.key("teleop", "takeover")

    # executive side
    def mission(self, part: str) -> str:
        """``part`` is ``pause`` | ``resume`` | ``cancel`` | ``status`` | ``tree`` | ..."""
        return self.key("mission", part)

    @property
    def executive_alive(self) -> str:
        return self.key("mission", "alive")

    def executive_token(self, owner: str) -> str:
        """Liveliness token of one executive session that may own goals (the backend's
        executive dead-man watches ``executive/*``)."""
        return self.key("executive", owner)


def site_gas_key(detector_id: str) -> str:
    return f"{SITE}/gas/{detector_id}"


SITE_GAS_ALL = f"{SITE}/gas/*"


def encode(message: Mapping[str, Any]) -> bytes:
    """JSON with the schema version stamped in."""
    return json.dumps({"v": SCHEMA_VERSION, **message}, separators=(",", ":")).encode()


def decode(payload: bytes | None) -> dict[str, Any]:
    """Parse a payload; a wrong version or a non-object is a ProtocolError."""
    if not payload:
        return {}
    try:
        message = json.loads(payload)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ProtocolError(f"payload is not JSON: {exc}") from None
    if not isinstance(message, dict):
        raise ProtocolError("payload must be a JSON object")
    version = message.get("v", SCHEMA_VERSION)
    if version != SCHEMA_VERSION:
        raise ProtocolError(
            f"schema version {version} is not supported (expected {SCHEMA_VERSION})"
        )
    return message
