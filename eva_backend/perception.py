"""The perception service (``srv/perception``): new-obstacle mapping on the driver's scans.

Requests: ``{op: start, method, reset?}``, ``{op: stop}``, ``{op: snapshot}`` and
``{op: outline, center: [x, y], side}``. The algorithms are the pure ones of
``eva_missions.perception``; the server feeds every scan the driver takes to
:meth:`PerceptionService.on_scan`, with the pose estimate and turn rate of that scan, so
a real robot gets exactly what the simulator gets.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from eva_backend.messages import Scan


class PerceptionService:
    def __init__(self, grid_map: Callable[[], Any]) -> None:
        self._grid_map = grid_map
        self.detector: Any = None
        self.method: str | None = None
        self.mapping = False

    def on_scan(self, scan: Scan) -> None:
        if self.mapping and self.detector is not None:
            self.detector.integrate(
                scan.pose,
                scan.ranges,
                scan.angle_min,
                scan.angle_increment,
                scan.range_max,
                pose_std=scan.pose_std,
                angular_speed=scan.angular_speed,
            )

    def handle(self, request: dict[str, Any]) -> dict[str, Any]:
        op = request.get("op")
        if op == "start":
            return self._start(request)
        if op in ("stop", "snapshot"):
            if op == "stop":
                self.mapping = False
            return {"ok": True, **self._obstacles()}
        if op == "outline":
            return self._outline(request)
        return {"ok": False, "error": f"unknown op '{op}' (known: start, stop, snapshot, outline)"}

    def _start(self, request: dict[str, Any]) -> dict[str, Any]:
        from eva_missions.perception.obstacles import METHODS, make_detector

        method = request.get("method", "expected_range")
        if method not in METHODS:
            known = ", ".join(METHODS)
            return {"ok": False, "error": f"unknown method '{method}' (known: {known})"}
        if self.detector is None or method != self.method or request.get("reset", False):
            self.detector = make_detector(method, self._grid_map())
            self.method = method
        self.mapping = True
        return {"ok": True, "method": method}

    def _outline(self, request: dict[str, Any]) -> dict[str, Any]:
        from eva_missions.perception.outline import refine_outline

        if self.detector is None:
            return {"ok": False, "error": "obstacle mapping was never started"}
        center = request.get("center", [0.0, 0.0])
        if not isinstance(center, (list, tuple)) or len(center) != 2:
            raise ValueError("'center' must be [x, y]")
        outline = refine_outline(
            self.detector.grid,
            self._grid_map(),
            (float(center[0]), float(center[1])),
            float(request.get("side", 0.6)),
        )
        return {"ok": True, "outline": [[round(x, 3), round(y, 3)] for x, y in outline]}

    def _obstacles(self) -> dict[str, Any]:
        if self.detector is None:
            return {"obstacles": [], "removed": [], "method": None}
        from eva_missions.perception.obstacles import removed_objects

        found = [o.to_record() for o in self.detector.detect()]
        removed = removed_objects(self.detector) if hasattr(self.detector, "grid") else []
        return {"obstacles": found, "removed": removed, "method": self.method}
