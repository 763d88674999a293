"""The backend's perception service: obstacle mapping on the LiDAR stream.

Requests (``srv/perception``): ``{op: start, method}``, ``{op: stop}``,
``{op: snapshot}`` and ``{op: outline, center: [x, y], side}``. The algorithms are the
pure ones of ``eva_missions.perception``; a real robot backend serves them the same way.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from sim_backend.simulator import Simulation

METHODS = ("baseline", "expected_range")


class PerceptionService:
    def __init__(self, sim: Simulation) -> None:
        self.sim = sim
        self.detector: Any = None
        self.method: str | None = None
        self.mapping = False
        sim.scan_listeners.append(self._on_scan)

    def _on_scan(self, pose, scan, pose_std: float, angular_speed: float) -> None:
        if self.mapping and self.detector is not None:
            self.detector.integrate(
                pose,
                scan["ranges"],
                scan["angle_min"],
                scan["angle_increment"],
                scan["range_max"],
                pose_std=pose_std,
                angular_speed=angular_speed,
            )

    def handle(self, request: dict[str, Any]) -> dict[str, Any]:
        op = request.get("op")
        from eva_missions.perception.obstacles import make_detector
        from eva_missions.perception.outline import refine_outline

        if op == "start":
            method = request.get("method", "expected_range")
            if method not in METHODS:
                return {
                    "ok": False,
                    "error": f"unknown method '{method}' (known: {', '.join(METHODS)})",
                }
            if self.detector is None or method != self.method or request.get("reset", False):
                self.detector = make_detector(method, self.sim.world.grid)
                self.method = method
            self.mapping = True
            return {"ok": True, "method": method}
        if op in ("stop", "snapshot"):
            if op == "stop":
                self.mapping = False
            return {"ok": True, **self._obstacles()}
        if op == "outline":
            if self.detector is None:
                return {"ok": False, "error": "obstacle mapping was never started"}
            center = request.get("center", [0.0, 0.0])
            outline = refine_outline(
                self.detector.grid,
                self.sim.world.grid,
                (float(center[0]), float(center[1])),
                float(request.get("side", 0.6)),
            )
            return {"ok": True, "outline": [[round(x, 3), round(y, 3)] for x, y in outline]}
        return {"ok": False, "error": f"unknown op '{op}'"}

    def _obstacles(self) -> dict[str, Any]:
        if self.detector is None:
            return {"obstacles": [], "removed": [], "method": None}
        from eva_missions.perception.obstacles import removed_objects

        found = [o.to_record() for o in self.detector.detect()]
        removed = removed_objects(self.detector) if hasattr(self.detector, "grid") else []
        return {"obstacles": found, "removed": removed, "method": self.method}
