"""``circle_obstacle``: drive around a target with obstacle mapping on; output its outline.

1. Obstacle mapping is switched on (``perception`` ``start``; earlier detections stay).
2. The start is the reachable point on the circle of ``radius`` nearest by path, among
   36 candidates of ``srv/view_poses`` whose footprint fits, heading along the
   counter-clockwise tangent; the skill drives there (the next candidate when that drive
   is ``unreachable`` or ``blocked``).
3. The backend's ``circle`` action drives once around, closed loop; where a wall or
   another obstacle cuts the circle it shrinks the radius toward the target or widens it
   past the obstacle, and comes back to the radius after. Only where no radius passes
   does it give up that arc (never driving into anything): the skill then fails with
   ``enclosed`` (no loop around the target exists), after recording what it saw.
4. The perception service refines the outline in the square of side ``2 * radius``
   around the centre (closing, largest external contour, Ramer-Douglas-Peucker).

Output ``{outline, arc_deg, blocked_arcs}``; an obstacle target's record in the report
gets the new ``outline``.
"""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from skills.base import ActionSkill
from skills.photograph import RETRY_REASONS, target_of

START_CANDIDATES = 36


class CircleObstacle(ActionSkill):
    action = "navigate"

    def on_start(self) -> None:
        super().on_start()
        self.xy, self.target_id, self.size = target_of(self.args["target"])
        self.starts: list[list[float]] | None = None
        self.phase = "approach"

    def make_goal(self) -> dict[str, Any] | None:
        if self.starts is None:
            answer = self.backend.call("perception", {"op": "start"})
            if not answer.get("ok", False):
                self.fail("perception_error", str(answer.get("error", "")))
                return None
            self.starts = self._start_poses()
        if not self.starts:
            self.fail("no_start", "no point of the circle fits the robot and can be reached")
            return None
        return {"pose": self.starts.pop(0), "tolerance": 0.05}

    def _start_poses(self) -> list[list[float]]:
        """Candidate start poses (tangent heading) that fit and can be reached, nearest first."""
        answer = self.backend.call(
            "view_poses",
            {
                "target": list(self.xy),
                "radius": float(self.args["radius"]),
                "candidates": START_CANDIDATES,
                "size": self.size,
                "heading": "tangent",
            },
        )
        found = [
            c for c in answer.get("candidates", []) if c["fits"] and c["path_length"] is not None
        ]
        found.sort(key=lambda c: c["path_length"])
        return [c["pose"] for c in found]

    def on_aborted(self, reason: str) -> Status:
        if self.phase == "approach" and reason in RETRY_REASONS and self.starts:
            goal = self.make_goal()
            status = self.send(goal) if goal is not None else Status.FAILURE
            return Status.RUNNING if status is None else status
        return self.fail(reason)

    def on_success(self, result: GoalResult) -> Status:
        if self.phase == "approach":
            self.phase = "circle"
            goal = {
                "center": list(self.xy),
                "radius": float(self.args["radius"]),
                "speed": float(self.args["speed"]),
            }
            status = self.send(goal, action="circle")
            return Status.RUNNING if status is None else status
        return self._finish(result)

    def _finish(self, result: GoalResult) -> Status:
        side = 2.0 * float(self.args["radius"])
        answer = self.backend.call(
            "perception", {"op": "outline", "center": list(self.xy), "side": side}
        )
        if not answer.get("ok", False):
            return self.fail("perception_error", str(answer.get("error", "")))
        outline = answer.get("outline", [])
        value = {
            "outline": outline,
            "arc_deg": result.get("arc_deg_done"),
            "blocked_arcs": result.get("blocked_arcs", []),
        }
        self.ctx.record(
            "circled",
            self.name,
            target=list(self.xy),
            outline=outline,
            arc_deg=value["arc_deg"],
            blocked_arcs=value["blocked_arcs"],
            collisions_avoided=result.get("collisions_avoided"),
        )
        if self.target_id is not None:
            record = self.ctx.obstacles.setdefault(self.target_id, dict(self.args["target"]))
            record["outline"] = outline
        self.output(value)
        if value["blocked_arcs"]:
            arcs = ", ".join(f"{a:g}..{b:g}" for a, b in value["blocked_arcs"])
            return self.fail("enclosed", f"no loop around the target: blocked {arcs} deg")
        return Status.SUCCESS


CircleObstacle.manifest = Manifest(
    name="circle_obstacle",
    doc="Drive around the target closed loop, clear of walls, mapping; output its outline.",
    args=(
        Arg(
            "target",
            "target",
            doc="obstacle record {id, x, y, size} or a point [x, y]",
            unit="m",
        ),
        Arg("radius", "float", 0.6, "radius of the circle around the target", "m", 0.3, 2.0),
        Arg("speed", "float", 0.125, "driving speed along the circle", "m/s", 0.02, 0.26),
        Arg("timeout", "float", 600.0, "give up (and stop) after this long", "s", 1.0, 86400.0),
        Arg("output", "str", "", "blackboard variable for {outline, arc_deg, blocked_arcs}"),
    ),
    outputs=("outline", "arc_deg", "blocked_arcs"),
    failure_reasons=(
        "no_start",
        "unreachable",
        "blocked",
        "not_on_circle",
        "perception_error",
        "enclosed",
        "timeout",
        "backend_lost",
    ),
    factory=CircleObstacle,
)
