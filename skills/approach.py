"""``approach``: drive to a free, reachable stand-off pose near a target, facing it.

The alarm response's way to a mounted detector: candidate poses on a circle of
``radius`` around the target (``srv/view_poses``: footprint in known free space,
ranked by path length); the best reachable one wins, the next is tried when a drive
fails as ``unreachable`` or ``blocked``. Line of sight is not required: a detector on
the far side of a thin wall still has its air measured beside it.
"""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from skills.base import ActionSkill
from skills.photograph import RETRY_REASONS, request_view_poses, target_of


class Approach(ActionSkill):
    action = "navigate"

    def on_start(self) -> None:
        super().on_start()
        self.xy, _, self.size = target_of(self.args["target"])
        self.queue: list[list[float]] | None = None

    def make_goal(self) -> dict[str, Any] | None:
        if self.queue is None:
            found = request_view_poses(self, self.xy, size=0.1)
            self.queue = [
                c["pose"] for c in found if c.get("fits") and c.get("path_length") is not None
            ]
        if not self.queue:
            self.fail(
                "unreachable", f"no free, reachable pose {self.args['radius']} m from the target"
            )
            return None
        pose = self.queue.pop(0)
        self.feedback(pose=[round(v, 2) for v in pose], remaining_candidates=len(self.queue))
        return {"pose": pose, "tolerance": 0.1}

    def on_aborted(self, reason: str) -> Status:
        if reason in RETRY_REASONS and self.queue:
            goal = self.make_goal()
            status = self.send(goal) if goal is not None else Status.FAILURE
            return Status.RUNNING if status is None else status
        return self.fail(reason)

    def on_success(self, result: GoalResult) -> Status:
        self.output({"pose": result.get("pose")})
        self.ctx.record("approached", self.name, target=list(self.xy), pose=result.get("pose"))
        return Status.SUCCESS


Approach.manifest = Manifest(
    name="approach",
    doc="Drive to a free, reachable pose at a stand-off distance from a target, facing it.",
    args=(
        Arg("target", "target", doc="obstacle record or point [x, y]", unit="m"),
        Arg("radius", "float", 0.5, "stand-off distance", "m", 0.2, 3.0),
        Arg("candidates", "int", 16, "poses tried on the circle", None, 4, 72),
        Arg("timeout", "float", 120.0, "give up after this long", "s", 1.0, 3600.0),
        Arg("output", "str", "", "blackboard variable for {pose}"),
    ),
    outputs=("pose",),
    failure_reasons=("unreachable", "blocked", "timeout", "backend_lost"),
    factory=Approach,
)
