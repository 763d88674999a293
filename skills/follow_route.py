"""``follow_route``: visit checkpoints in order; a blocked one is skipped, not fatal.

Progress (index, visited, skipped) is kept on the blackboard under
``<node>.progress``: a route halted by a pause, a guard or a takeover resumes at the
checkpoint it was chasing, and the goal that was being chased is sent again, not the
whole route. A route that completed starts from the first checkpoint next time.
"""

from __future__ import annotations

import math
from typing import Any

from py_trees.common import Status

from eva_missions.geometry import heading_to
from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalFeedback, GoalResult
from skills.base import ActionSkill

SKIPPABLE = ("unreachable", "blocked", "invalid_goal", "timeout")


def route_headings(points: list[list[float]]) -> list[float]:
    """Each checkpoint faces the next one; the last keeps the last leg's direction."""
    headings = []
    for i, point in enumerate(points):
        if len(point) > 2:
            headings.append(float(point[2]))
        elif i + 1 < len(points):
            headings.append(heading_to(point, points[i + 1]))
        elif i > 0:
            headings.append(heading_to(points[i - 1], point))
        else:
            headings.append(0.0)
    return headings


class FollowRoute(ActionSkill):
    action = "navigate"

    @property
    def progress_key(self) -> str:
        return f"{self.name}.progress"

    def on_start(self) -> None:
        super().on_start()
        points = [list(map(float, p)) for p in self.args["waypoints"]]
        self.points = points
        self.headings = (
            route_headings(points) if self.args["headings"] == "auto" else [None] * len(points)
        )
        progress = self.ctx.blackboard.get(self.progress_key)
        if not progress or progress.get("done") or progress.get("n", len(points)) != len(points):
            progress = {"index": 0, "n": len(points), "visited": [], "skipped": [], "done": False}
            self.ctx.blackboard[self.progress_key] = progress
        elif progress["index"] > 0:
            progress["n"] = len(points)
            self.ctx.record("route_resumed", self.name, checkpoint=progress["index"])
        self.progress = progress

    def make_goal(self) -> dict[str, Any] | None:
        index = self.progress["index"]
        if index >= len(self.points):
            return None
        x, y = self.points[index][:2]
        heading = self.headings[index]
        pose = [x, y] if heading is None else [x, y, heading]
        self.ctx.record("checkpoint_start", self.name, index=index, point=[x, y])
        return {"pose": pose, "tolerance": float(self.args["tolerance"])}

    def make_next(self) -> Status:
        goal = self.make_goal()
        if goal is None:
            return self._finish()
        status = self.send(goal)
        return Status.RUNNING if status is None else status

    def on_tick(self) -> Status:
        if self.goal_id is None and self.progress["index"] >= len(self.points):
            return self._finish()
        return super().on_tick()

    def on_wait_for_result(self, feedback: GoalFeedback) -> Status:
        index = self.progress["index"]
        self.feedback(
            checkpoint=f"{index + 1}/{len(self.points)}",
            distance_remaining=float(feedback.get("distance_remaining", math.nan)),
            skipped=len(self.progress["skipped"]),
        )
        limit = self.args.get("waypoint_timeout")
        if limit and self.ctx.now() - self.goal_sent_at > float(limit):
            self.cancel_goal()
            return self._skip_or_fail("timeout")
        return Status.RUNNING

    def on_success(self, result: GoalResult) -> Status:
        index = self.progress["index"]
        self.progress["visited"].append({"index": index, "point": self.points[index][:2]})
        self.ctx.record("checkpoint_reached", self.name, index=index)
        self.progress["index"] = index + 1
        return self.make_next()

    def on_aborted(self, reason: str) -> Status:
        return self._skip_or_fail(reason)

    def _skip_or_fail(self, reason: str) -> Status:
        index = self.progress["index"]
        if self.args["on_unreachable"] == "skip" and reason in SKIPPABLE:
            self.progress["skipped"].append(
                {"index": index, "point": self.points[index][:2], "reason": reason}
            )
            self.ctx.record("checkpoint_skipped", self.name, index=index, reason=reason)
            self.progress["index"] = index + 1
            return self.make_next()
        return self.fail(reason, f"checkpoint {index + 1} of {len(self.points)}")

    def _finish(self) -> Status:
        self.progress["done"] = True
        summary = {"visited": self.progress["visited"], "skipped": self.progress["skipped"]}
        self.output(summary)
        checkpoints = self.ctx.report_extra.setdefault(
            "checkpoints", {"visited": [], "skipped": []}
        )
        checkpoints["visited"] += [v["point"] for v in self.progress["visited"]]
        checkpoints["skipped"] += [
            {"point": s["point"], "reason": s["reason"]} for s in self.progress["skipped"]
        ]
        return Status.SUCCESS

    def timeout(self) -> float | None:
        return None  # per checkpoint, see waypoint_timeout


FollowRoute.manifest = Manifest(
    name="follow_route",
    doc="Visit checkpoints in order; skip (and record) one that cannot be reached.",
    args=(
        Arg("waypoints", "route", doc="checkpoints [[x, y] or [x, y, yaw], ...]", unit="m"),
        Arg(
            "headings",
            "enum",
            "auto",
            "auto: each checkpoint faces the next; none: any heading",
            choices=("auto", "none"),
        ),
        Arg(
            "on_unreachable",
            "enum",
            "skip",
            "skip the checkpoint and go on, or fail the route",
            choices=("skip", "fail"),
        ),
        Arg(
            "waypoint_timeout",
            "float",
            120.0,
            "give up a checkpoint after this long",
            "s",
            1.0,
            3600.0,
        ),
        Arg("tolerance", "float", 0.1, "distance that counts as reached", "m", 0.02, 1.0),
        Arg("output", "str", "", "blackboard variable for {visited, skipped}"),
    ),
    outputs=("visited", "skipped"),
    failure_reasons=("unreachable", "blocked", "invalid_goal", "timeout", "backend_lost"),
    factory=FollowRoute,
)
