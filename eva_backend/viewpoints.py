"""``srv/view_poses``: where the robot can stand to see or circle a target.

``{target: [x, y], radius, candidates, size, heading}`` -> ``{candidates: [...]}``, best
first, on the robot's current costmap (the driver's, or the one the server keeps from
the map and the scans) from the estimated pose. ``heading``: ``face`` (the target) or
``tangent`` (counter-clockwise). The candidate semantics are those of
``sim_backend.viewpoints`` (fits in known free space, line of sight, planned path
length). A malformed request raises ValueError (answered as an error).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from eva_backend.server import BackendServer


def view_poses_reply(server: BackendServer, request: dict[str, Any]) -> dict[str, Any]:
    from sim_backend.planner import plan
    from sim_backend.viewpoints import view_candidates

    target = request.get("target")
    if not isinstance(target, (list, tuple)) or len(target) != 2:
        raise ValueError("'target' must be [x, y]")
    xy = (float(target[0]), float(target[1]))
    radius = float(request.get("radius", 1.0))
    n = int(request.get("candidates", 10))
    size = float(request.get("size", 0.4))
    heading = request.get("heading", "face")
    if not (math.isfinite(xy[0]) and math.isfinite(xy[1])) or not 0.0 < radius <= 5.0:
        raise ValueError("target must be finite and radius in (0, 5] m")
    if not 1 <= n <= 72 or heading not in ("face", "tangent"):
        raise ValueError("candidates must be 1..72 and heading 'face' or 'tangent'")
    costmap = server.costmap()
    params = getattr(server.driver, "planner_params", None)

    def plan_fn(start: tuple[float, float], goal: tuple[float, float]) -> Any:
        return plan(costmap, start, goal, params)

    found = view_candidates(
        costmap,
        plan_fn,
        server.driver.pose().xyyaw,
        xy,
        radius,
        n,
        target_size=size,
        tangent=heading == "tangent",
    )
    return {"candidates": found}
