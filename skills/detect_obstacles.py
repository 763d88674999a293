"""``detect_obstacles``: control the backend's obstacle mapping and read what it found."""

from __future__ import annotations

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from skills.base import Skill


class DetectObstacles(Skill):
    """One request to the perception service; succeeds on the same tick.

    ``start`` begins mapping (``method``: ``expected_range``, the default, or the
    original ``baseline``); ``stop`` ends it and outputs the obstacles; ``snapshot``
    outputs them while mapping goes on. Every obstacle also goes into the report.
    """

    # Without scans the mapping finds nothing, and "no obstacles" would read as a result
    # (a ROS robot whose scan topic is misnamed): fail unsupported instead.
    needs = ("scan",)

    def on_tick(self) -> Status:
        action = self.args["action"]
        request = {"op": action}
        if action == "start":
            request.update(method=self.args["method"], reset=bool(self.args["reset"]))
        answer = self.backend.call("perception", request)
        if not answer.get("ok", False):
            return self.fail("perception_error", str(answer.get("error", "")))
        if action != "start":
            obstacles = answer.get("obstacles", [])
            self.ctx.add_obstacles(obstacles)
            self.output([self.ctx.obstacles.get(str(o["id"]), o) for o in obstacles])
            if answer.get("removed"):
                self.ctx.report_extra["removed_objects"] = answer["removed"]
            self.feedback(obstacles=len(obstacles))
            self.ctx.record(
                "obstacles", self.name, count=len(obstacles), ids=[o["id"] for o in obstacles]
            )
        return Status.SUCCESS


DetectObstacles.manifest = Manifest(
    name="detect_obstacles",
    doc="Start or stop the LiDAR obstacle mapping; output the obstacles found so far.",
    args=(
        Arg(
            "action",
            "enum",
            "snapshot",
            "start | stop | snapshot",
            choices=("start", "stop", "snapshot"),
        ),
        Arg(
            "method",
            "enum",
            "expected_range",
            "detection method",
            choices=("expected_range", "baseline"),
        ),
        Arg("reset", "bool", False, "start: forget what an earlier mapping found"),
        Arg("output", "str", "", "blackboard variable for the list of {id, x, y, size, outline}"),
    ),
    outputs=("obstacles",),
    failure_reasons=("perception_error", "backend_lost"),
    factory=DetectObstacles,
)
