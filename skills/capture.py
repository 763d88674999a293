"""``capture``: a photo from where the robot stands, toward a target, RGB or IR.

The skill does not drive. It turns in place to face the target (``rotate``) when the
robot's estimated heading is off by more than ``tolerance_deg``, checks the line of sight
on the robot's map (the segment from the robot to the target, stopping half the target's
size short of it, must cross no occupied or unknown cell of the map the backend serves),
then grabs one frame of ``camera/<camera>`` and saves it as
``<report>/captures/<stem>_<camera>.png``.
Its output is ``{photo, pose, target, camera, t, width, height, hfov_deg}``: ``pose`` is
the estimated pose the backend attached to the frame.

The map check uses only the map (``world_info``), never ground truth: an obstacle that
is not on the map can still hide the target.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from py_trees.common import Status

from eva_missions.geometry import heading_to, wrap_angle
from eva_missions.gridmap import GridMap, MapError
from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from eva_missions.report.paths import UnsafePath, report_path, safe_stem
from skills.base import ActionSkill
from skills.photograph import target_name, target_of

TURN_SPEED = 1.0  # rad/s: the rotate goal's speed (the simulator's limit is about 1.8)
_MAPS: dict[int, tuple[Any, GridMap]] = {}  # backend info id -> decoded map (decoded once)


def map_of(info: Mapping[str, Any]) -> GridMap | None:
    """The backend's map from its world info, decoded once per info record."""
    cached = _MAPS.get(id(info))
    if cached is not None and cached[0] is info:
        return cached[1]
    wire = info.get("map")
    if not wire:
        return None
    try:
        grid = GridMap.from_wire(wire)
    except (MapError, ValueError, TypeError, KeyError):
        return None
    _MAPS.clear()  # one backend per process in practice: keep only the latest
    _MAPS[id(info)] = (info, grid)
    return grid


def line_of_sight(
    grid: GridMap, origin: tuple[float, float], target: tuple[float, float], clearance: float
) -> bool:
    """No occupied or unknown map cell on the segment, up to ``clearance`` from the target.

    Sampled every half cell; samples off the map count as blocked."""
    length = math.hypot(target[0] - origin[0], target[1] - origin[1])
    reach = length - clearance
    if reach <= 0.0:
        return True
    # The map is a rectangle: with both ends on it, so is the whole segment, and the
    # samples below are bounded by its size (a target 1e6 m away took gigabytes).
    end_x = origin[0] + (target[0] - origin[0]) * reach / length
    end_y = origin[1] + (target[1] - origin[1]) * reach / length
    if not (grid.contains(*origin) and grid.contains(end_x, end_y)):
        return False
    steps = max(2, int(math.ceil(reach / (0.5 * grid.resolution))) + 1)
    s = np.linspace(0.0, reach, steps)
    px = origin[0] + (target[0] - origin[0]) * s / length
    py = origin[1] + (target[1] - origin[1]) * s / length
    ix, iy = grid.world_to_cell(px, py)
    if not grid.in_bounds(ix, iy).all():
        return False
    blocked = grid.occupied[iy, ix] | ~grid.known[iy, ix]
    return not bool(blocked.any())


def save_frame(skill: ActionSkill, camera: str, relative: str) -> tuple[str, dict] | Status:
    """Grab one frame of ``camera/<camera>`` into the report at ``relative``; returns
    ``(relative, attachment)``, or the skill's failure when it cannot be saved."""
    png, meta = skill.backend.call_raw(f"camera/{camera}")
    if skill.ctx.report_dir is not None:
        try:
            path = report_path(Path(skill.ctx.report_dir), relative)
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(png)
        except (OSError, UnsafePath) as exc:
            return skill.fail("photo_not_saved", str(exc))
    return relative, meta


class Capture(ActionSkill):
    action = "rotate"

    def on_start(self) -> None:
        super().on_start()
        self.xy, self.target_id, self.size = target_of(self.args["target"])
        self.turned = False

    def make_goal(self) -> dict[str, Any] | None:
        x, y, yaw = self.backend.pose
        grid = map_of(self.backend.info or {})
        if grid is not None and not line_of_sight(grid, (x, y), self.xy, 0.5 * self.size):
            self.fail("no_line_of_sight", f"the map blocks the view from ({x:.2f}, {y:.2f})")
            return None
        error = wrap_angle(heading_to((x, y), self.xy) - yaw)
        if self.turned or abs(error) <= math.radians(float(self.args["tolerance_deg"])):
            return None  # facing the target: on_no_goal takes the photo
        self.turned = True
        return {"angle": error, "speed": TURN_SPEED}

    def on_no_goal(self) -> Status:
        return Status.FAILURE if self.reason else self._take()

    def on_success(self, result: GoalResult) -> Status:
        return self._take()

    def _take(self) -> Status:
        camera = str(self.args["camera"])
        stem = (
            safe_stem(self.args["stem"])
            if self.args["stem"]
            else target_name(self.xy, self.target_id)
        )
        saved = save_frame(self, camera, f"captures/{stem}_{camera}.png")
        if isinstance(saved, Status):
            return saved
        relative, meta = saved
        record = {
            "photo": relative,
            "pose": meta.get("pose", list(self.backend.pose)),
            "target": list(self.xy),
            "camera": camera,
            "t": meta.get("t", self.ctx.now()),
            "width": meta.get("width"),
            "height": meta.get("height"),
            "hfov_deg": meta.get("hfov_deg"),
        }
        self.ctx.record("capture", self.name, **record)
        self.output(record)
        return Status.SUCCESS


Capture.manifest = Manifest(
    name="capture",
    doc="Turn toward the target where the robot stands and save an RGB or IR photo of it.",
    args=(
        Arg(
            "target",
            "target",
            doc="obstacle record {id, x, y, size} or a point [x, y]",
            unit="m",
        ),
        Arg("camera", "enum", "rgb", "which camera", choices=("rgb", "ir")),
        Arg("tolerance_deg", "float", 5.0, "turn first when off by more", "deg", 0.5, 180.0),
        Arg("stem", "str", "", "file stem of the photo (default: the target's id or x_y)"),
        Arg("timeout", "float", 60.0, "give up (and stop) after this long", "s", 1.0, 86400.0),
        Arg("output", "str", "", "blackboard variable for the capture record"),
    ),
    outputs=("photo", "pose", "target", "camera", "t", "width", "height", "hfov_deg"),
    failure_reasons=(
        "no_line_of_sight",
        "timeout",
        "photo_not_saved",
        "unsupported",
        "backend_lost",
    ),
    factory=Capture,
)
