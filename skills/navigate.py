"""``navigate``: drive to a pose with the backend's navigation action."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from skills.base import ActionSkill


class Navigate(ActionSkill):
    action = "navigate"

    def make_goal(self) -> dict[str, Any]:
        return {
            "pose": [float(v) for v in self.args["goal"]],
            "tolerance": float(self.args["tolerance"]),
        }

    def on_success(self, result: GoalResult) -> Status:
        self.output({"pose": result.get("pose")})
        return Status.SUCCESS


Navigate.manifest = Manifest(
    name="navigate",
    doc="Drive to a goal pose; the backend plans around known and newly seen obstacles.",
    args=(
        Arg("goal", "pose", doc="[x, y] or [x, y, yaw] in the map frame", unit="m"),
        Arg(
            "tolerance",
            "float",
            0.1,
            "distance to the goal that counts as reached",
            "m",
            0.02,
            2.0,
        ),
        Arg("timeout", "float", 300.0, "give up (and stop) after this long", "s", 1.0, 86400.0),
        Arg("output", "str", "", "blackboard variable for {pose}"),
    ),
    outputs=("pose",),
    failure_reasons=(
        "invalid_goal",
        "unreachable",
        "blocked",
        "timeout",
        "backend_lost",
        "preempted",
    ),
    factory=Navigate,
)
