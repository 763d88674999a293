"""``dock`` (charge on the dock) and ``return_to_dock`` (drive to the dock, then charge)."""

from __future__ import annotations

import math
from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from skills.base import ActionSkill

DOCK_RADIUS_M = 0.3  # where the dock charges (the backend's own radius)


class Dock(ActionSkill):
    action = "dock"

    def make_goal(self) -> dict[str, Any] | None:
        return {"until": float(self.args["until"])}

    def on_success(self, result: GoalResult) -> Status:
        self.ctx.record("charged", self.name, battery=result.get("battery"))
        return Status.SUCCESS


class ReturnToDock(ActionSkill):
    """Navigate to the world's dock pose, then charge (``charge: false`` only drives)."""

    action = "navigate"

    def on_start(self) -> None:
        super().on_start()
        self.phase = "drive"

    def make_goal(self) -> dict[str, Any] | None:
        dock = (self.backend.info or {}).get("dock")
        if not dock:
            self.fail("no_dock", "the backend has no dock pose")
            return None
        return {"pose": [float(v) for v in dock], "tolerance": 0.1}

    def on_success(self, result: GoalResult) -> Status:
        if self.phase == "drive" and not self._on_dock():
            # the drive said it arrived; the robot is home only where the backend puts it
            return self.fail("not_at_dock", "the drive ended away from the dock")
        if self.phase == "drive" and self.args["charge"]:
            self.phase = "charge"
            status = self.send({"until": float(self.args["until"])}, action="dock")
            return Status.RUNNING if status is None else status
        if self.phase == "charge":
            self.ctx.record("charged", self.name, battery=result.get("battery"))
        return Status.SUCCESS

    def _on_dock(self) -> bool:
        dock = (self.backend.info or {}).get("dock") or []
        x, y, _ = self.backend.pose
        return len(dock) >= 2 and math.hypot(x - dock[0], y - dock[1]) <= DOCK_RADIUS_M


_DOCK_ARGS = (
    Arg("until", "float", 1.0, "charge until the battery reaches this level", None, 0.05, 1.0),
    Arg("timeout", "float", 36000.0, "give up after this long", "s", 1.0, 86400.0),
)
Dock.manifest = Manifest(
    name="dock",
    doc="Charge on the dock (the robot must stand on it).",
    args=_DOCK_ARGS,
    failure_reasons=("not_at_dock", "no_dock", "timeout", "backend_lost"),
    factory=Dock,
)
ReturnToDock.manifest = Manifest(
    name="return_to_dock",
    doc="Drive to the dock and charge.",
    args=(Arg("charge", "bool", True, "charge once there"), *_DOCK_ARGS),
    failure_reasons=(
        "no_dock",
        "unreachable",
        "blocked",
        "not_at_dock",
        "timeout",
        "backend_lost",
    ),
    factory=ReturnToDock,
)
