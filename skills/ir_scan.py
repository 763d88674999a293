"""``ir_scan``: turn in place taking IR images; record the bearing of every cold region."""

from __future__ import annotations

import math
from typing import Any

import cv2
import numpy as np
from py_trees.common import Status

from eva_missions.geometry import wrap_angle
from eva_missions.manifest import Arg, Manifest
from eva_missions.perception.ir import detect_cold_region
from eva_missions.protocol import GoalResult
from eva_missions.transport.errors import RemoteError
from skills.base import ActionSkill


class IrScan(ActionSkill):
    """Images every ``step`` degrees over ``turn`` degrees (the first before turning).

    Each cold region (the brief's HSV test, at least ``min_area`` pixels) gives an
    observation ``{x, y, yaw, bearing, cx, offset_px, area}`` with ``bearing`` in the map
    frame, ready for triangulation. With ``keep: central`` (the default) only the view
    with the region nearest the image centre is kept; the observations go to the output
    and to the report's ``gas.ir_observations``.
    """

    action = "rotate"

    def on_start(self) -> None:
        super().on_start()
        turns = round(float(self.args["turn"]) / float(self.args["step"]))
        self.views = max(1, turns if float(self.args["turn"]) >= 360.0 else turns + 1)
        self.taken = 0
        self.observations: list[dict[str, Any]] = []

    def make_goal(self) -> dict[str, Any] | None:
        """Image where the robot stands, then turn on unless every view is taken."""
        self._capture()
        if self.taken >= self.views:
            return None
        return {"angle": math.radians(float(self.args["step"])), "speed": 0.6}

    def on_no_goal(self) -> Status:
        return self._finish()

    def on_success(self, result: GoalResult) -> Status:
        goal = self.make_goal()
        if goal is None:
            return self._finish()
        status = self.send(goal)
        return Status.RUNNING if status is None else status

    def _capture(self) -> None:
        png, meta = self.backend.call_raw("camera/ir")
        bgr = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
        if bgr is None:
            raise RemoteError("camera/ir: the frame is not an image")
        image = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        self.taken += 1
        x, y, yaw = (float(v) for v in meta["pose"])
        region = detect_cold_region(
            image, min_area=float(self.args["min_area"]), hfov_deg=float(meta.get("hfov_deg", 62.2))
        )
        self.feedback(views=f"{self.taken}/{self.views}", detections=len(self.observations))
        if region is None:
            return
        bearing = wrap_angle(yaw + region.bearing)
        self.observations.append(
            {
                "x": round(x, 4),
                "y": round(y, 4),
                "yaw": round(yaw, 4),
                "bearing": round(bearing, 4),
                "cx": round(region.cx, 1),
                "offset_px": round(abs(region.cx + 0.5 - image.shape[1] / 2), 1),
                "area": round(region.area, 1),
                "t": self.ctx.now(),
            }
        )

    def _finish(self) -> Status:
        if self.args["keep"] == "central" and self.observations:
            # A plume cut off at the image's edge gives a bearing several degrees off, and
            # several rays from one stop pull a triangulation toward that stop: keep the
            # one view that has the region nearest the image centre (measured: the IR
            # leak error over 12 leaks fell from 0.17 m mean / 0.69 m max to 0.08 / 0.30).
            self.observations = [min(self.observations, key=lambda o: o["offset_px"])]
        self.output(self.observations)
        gas = self.ctx.report_extra.setdefault("gas", {})
        gas.setdefault("ir_observations", []).extend(self.observations)
        self.ctx.record("ir_scan", self.name, views=self.taken, detections=len(self.observations))
        return Status.SUCCESS


IrScan.manifest = Manifest(
    name="ir_scan",
    doc="Turn in place taking IR images; output the map-frame bearings of cold regions.",
    args=(
        Arg("turn", "float", 360.0, "how far to turn", "deg", 0.0, 720.0),
        Arg(
            "step",
            "float",
            30.0,
            "turn between images (below the 62 deg field of view)",
            "deg",
            5.0,
            60.0,
        ),
        Arg("min_area", "float", 50.0, "smallest cold region, in pixels", "px", 1.0, 1e6),
        Arg(
            "keep",
            "enum",
            "central",
            "central: one bearing per scan, the view nearest the image centre; all: every view",
            choices=("central", "all"),
        ),
        Arg("timeout", "float", 120.0, "give up after this long", "s", 1.0, 3600.0),
        Arg("output", "str", "", "blackboard variable for the observations"),
    ),
    outputs=("observations",),
    failure_reasons=("timeout", "backend_lost"),
    factory=IrScan,
)
