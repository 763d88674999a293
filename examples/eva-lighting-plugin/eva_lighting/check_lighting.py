"""``check_lighting``: is there light enough to photograph? (a plugin skill)

An inspection photo taken in the dark is worthless, so a mission can check the light
first and, say, switch on a lamp or skip the checkpoint. The skill takes one frame from
the backend's RGB camera (the ``camera/rgb`` service of docs/protocol.md), measures its
mean brightness (0-255) and succeeds when it is at least ``min_brightness``.
"""

from __future__ import annotations

import cv2
import numpy as np
from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from skills.base import Skill


class CheckLighting(Skill):
    """One frame, one verdict: SUCCESS (bright enough) or FAILURE ``too_dark``."""

    needs = ("camera/rgb",)

    def on_tick(self) -> Status:
        png, meta = self.backend.call_raw("camera/rgb")
        image = cv2.imdecode(np.frombuffer(png, dtype=np.uint8), cv2.IMREAD_GRAYSCALE)
        if image is None:
            return self.fail("bad_frame", "the camera frame is not a PNG image")
        brightness = float(image.mean())
        self.output({"brightness": round(brightness, 1), "pose": meta.get("pose")})
        self.ctx.record("lighting_checked", self.name, brightness=round(brightness, 1))
        if brightness < float(self.args["min_brightness"]):
            return self.fail("too_dark", f"mean brightness {brightness:.1f}")
        return Status.SUCCESS


CheckLighting.manifest = Manifest(
    name="check_lighting",
    doc="Measure the RGB camera's mean brightness; fail too_dark below a threshold.",
    args=(
        Arg("min_brightness", "float", 40.0, "least mean brightness (0-255)", None, 0.0, 255.0),
        Arg("output", "str", "", "blackboard variable for {brightness, pose}"),
    ),
    outputs=("brightness", "pose"),
    failure_reasons=("too_dark", "bad_frame", "backend_lost"),
    factory=CheckLighting,
)
