"""``save_frames``: save a camera frame whenever the operator asks (``eva capture``)."""

from __future__ import annotations

from pathlib import Path

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.report.paths import UnsafePath, report_path
from skills.base import Skill

REQUESTS = "capture_requests"  # blackboard counter the executive increments on ``capture``


class SaveFrames(Skill):
    """Runs until halted; each capture request saves ``photos/frame-NNN.png``."""

    def on_start(self) -> None:
        self.saved = int(self.ctx.blackboard.get("frames_saved", 0))

    def on_tick(self) -> Status:
        wanted = int(self.ctx.blackboard.get(REQUESTS, 0))
        while self.saved < wanted:
            png, meta = self.backend.call_raw(f"camera/{self.args['camera']}")
            self.saved += 1
            self.ctx.blackboard["frames_saved"] = self.saved
            name = f"photos/frame-{self.saved:03d}.png"
            if self.ctx.report_dir is not None:
                try:
                    path = report_path(Path(self.ctx.report_dir), name)
                    path.parent.mkdir(parents=True, exist_ok=True)
                    path.write_bytes(png)
                except (OSError, UnsafePath) as exc:
                    return self.fail("frame_not_saved", str(exc))
            self.ctx.report_extra.setdefault("frames", []).append(
                {"file": name, "pose": meta.get("pose"), "t": meta.get("t")}
            )
            self.ctx.record("frame_saved", self.name, file=name)
        self.feedback(frames=self.saved)
        return Status.RUNNING


SaveFrames.manifest = Manifest(
    name="save_frames",
    doc="Save a camera frame on each operator request (runs until halted).",
    args=(Arg("camera", "enum", "rgb", "which camera", choices=("rgb", "ir")),),
    failure_reasons=("frame_not_saved", "backend_lost"),
    factory=SaveFrames,
)
