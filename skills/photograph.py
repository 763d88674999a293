"""``photograph``: drive to a pose that sees the target and save an RGB image of it.

The backend ranks candidate poses (``srv/view_poses``: on a circle of ``radius``
around the target, facing it, footprint in known free space of the current costmap,
clear line of sight, by path length). The skill drives to the best one; when that
drive fails as ``unreachable`` or ``blocked`` it tries the next. At the pose it
captures ``camera/rgb`` and saves ``<report>/photos/<target id or x_y>.png`` (``camera: ir``:
``camera/ir``, ``..._ir.png``); an obstacle target gets ``photo`` set on its record in the
report's obstacle list.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from eva_missions.report.paths import UnsafePath, report_path, safe_stem
from skills.base import ActionSkill

RETRY_REASONS = ("unreachable", "blocked")
DEFAULT_SIZE = 0.4  # m: assumed size of a point target (sets the line-of-sight clearance)


def target_of(value: Any) -> tuple[tuple[float, float], str | None, float]:
    """``((x, y), id or None, size)`` of a target: an obstacle record or a point [x, y]."""
    if isinstance(value, dict):
        ident = value.get("id")
        size = value.get("size")
        size = float(size) if isinstance(size, (int, float)) and size > 0 else DEFAULT_SIZE
        return (float(value["x"]), float(value["y"])), None if ident is None else str(ident), size
    return (float(value[0]), float(value[1])), None, DEFAULT_SIZE


def usable(candidate: dict[str, Any]) -> bool:
    """A candidate of ``view_poses`` that fits, sees the target and can be reached."""
    return (
        bool(candidate.get("fits"))
        and bool(candidate.get("line_of_sight"))
        and (candidate.get("path_length") is not None)
    )


def request_view_poses(skill: ActionSkill, xy: tuple[float, float], size: float) -> list[dict]:
    """The backend's candidate poses around ``xy`` (``srv/view_poses``), best first."""
    answer = skill.backend.call(
        "view_poses",
        {
            "target": list(xy),
            "radius": float(skill.args["radius"]),
            "candidates": int(skill.args["candidates"]),
            "size": size,
        },
    )
    return answer.get("candidates", [])


def target_name(xy: tuple[float, float], ident: str | None) -> str:
    """File stem of a target's photo: its id made a safe file name (``../x`` and NUL bytes
    cannot leave the photos folder), else ``x_y`` in cm-rounded metres."""
    return safe_stem(ident) if ident is not None else f"{xy[0]:.2f}_{xy[1]:.2f}"


class Photograph(ActionSkill):
    action = "navigate"

    def on_start(self) -> None:
        super().on_start()
        self.xy, self.target_id, self.size = target_of(self.args["target"])
        self.queue: list[list[float]] | None = None  # candidate poses still to try
        self.pose: list[float] | None = None

    def make_goal(self) -> dict[str, Any] | None:
        if self.queue is None:
            found = request_view_poses(self, self.xy, self.size)
            self.queue = [c["pose"] for c in found if usable(c)]
            self.ctx.record("view_candidates", self.name, total=len(found), usable=len(self.queue))
        if not self.queue:
            self.fail("no_view", "no candidate pose fits, sees the target and is reachable")
            return None
        self.pose = self.queue.pop(0)
        return {"pose": self.pose, "tolerance": float(self.args["tolerance"])}

    def on_aborted(self, reason: str) -> Status:
        if reason in RETRY_REASONS and self.queue:
            self.ctx.record("view_pose_failed", self.name, pose=self.pose, reason=reason)
            goal = self.make_goal()
            status = self.send(goal) if goal is not None else Status.FAILURE
            return Status.RUNNING if status is None else status
        return self.fail(reason)

    def on_success(self, result: GoalResult) -> Status:
        camera = str(self.args["camera"])
        png, meta = self.backend.call_raw(f"camera/{camera}")
        stem = target_name(self.xy, self.target_id)
        relative = f"photos/{stem}.png" if camera == "rgb" else f"photos/{stem}_{camera}.png"
        if self.ctx.report_dir is not None:
            try:
                path = report_path(Path(self.ctx.report_dir), relative)
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(png)
            except (OSError, UnsafePath) as exc:
                return self.fail("photo_not_saved", str(exc))
        pose = meta.get("pose", result.get("pose"))
        self.ctx.record("photo", self.name, photo=relative, pose=pose, target=list(self.xy))
        if self.target_id is not None:
            record = self.ctx.obstacles.setdefault(self.target_id, dict(self.args["target"]))
            record["photo"] = relative
        self.output({"photo": relative, "pose": pose})
        return Status.SUCCESS


Photograph.manifest = Manifest(
    name="photograph",
    doc="Drive to the nearest (by path) pose that sees the target and save a photo of it.",
    args=(
        Arg(
            "target",
            "target",
            doc="obstacle record {id, x, y, size} or a point [x, y]",
            unit="m",
        ),
        Arg("radius", "float", 1.0, "distance of the camera pose from the target", "m", 0.3, 3.0),
        Arg("candidates", "int", 10, "candidate poses on the circle", None, 1, 72),
        Arg("tolerance", "float", 0.1, "reached within this of the pose", "m", 0.02, 0.5),
        Arg(
            "camera",
            "enum",
            "rgb",
            "which camera (ir: photos/<stem>_ir.png)",
            choices=("rgb", "ir"),
        ),
        Arg("timeout", "float", 300.0, "give up (and stop) after this long", "s", 1.0, 86400.0),
        Arg("output", "str", "", "blackboard variable for {photo, pose}"),
    ),
    outputs=("photo", "pose"),
    failure_reasons=(
        "no_view",
        "unreachable",
        "blocked",
        "timeout",
        "photo_not_saved",
        "backend_lost",
    ),
    factory=Photograph,
)
