"""``report.json``: what the executive knew of a run. Never any simulator ground truth."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, TypedDict, cast

from eva_missions.context import Event, MissionContext, ReportSections
from eva_missions.executive import RunResult
from eva_missions.protocol import WorldInfo

REPORT_VERSION = 1


class Photo(TypedDict):
    """A photo the run took: its file in the report directory, what and where."""

    t: float
    node: str | None
    photo: str | None
    target: Any  # the photographed target as the skill names it (an obstacle, a point)
    pose: list[float] | None


class GasCheck(TypedDict, total=False):
    """A ``gas_check`` result, with where the robot was; the check's own keys (mean,
    std, n, above, threshold) follow the event's detail."""

    t: float
    node: str | None
    at: list[float] | None
    unit: str
    mean: float
    std: float
    n: int
    above: bool
    threshold: float


class LogLine(TypedDict, total=False):
    t: float
    node: str | None
    level: str
    message: str


class Report(ReportSections):
    """``report.json``: what the executive knew of a run (REPORT_VERSION), and the
    sections its skills added."""

    version: int
    mission: str
    status: str
    reason: str | None
    cause: dict[str, Any] | None  # the ``last_failure`` that ended it
    handled: dict[str, int]
    outcome: Any  # the blackboard's ``outcome``, as the mission set it
    sim_time_s: float
    wall_time_s: float
    final_pose: list[float]
    distance_m: float
    path: list[list[float]]  # [t, x, y, yaw] samples of the estimated pose
    world: WorldInfo
    params: dict[str, Any]
    events: list[Event]
    obstacles: list[dict[str, Any]]
    photos: list[Photo]
    gas_readings: list[GasCheck]
    logs: list[LogLine]


def build_report(
    mission: str,
    result: RunResult,
    ctx: MissionContext,
    backend_info: WorldInfo,
    final_pose: tuple[float, float, float],
    extra: ReportSections | None = None,
) -> Report:
    return {
        "version": REPORT_VERSION,
        "mission": mission,
        "status": result.status,
        "reason": result.reason,
        "cause": result.cause,
        "handled": result.handled,
        "outcome": ctx.blackboard.get("outcome"),
        "sim_time_s": result.sim_time_s,
        "wall_time_s": result.wall_time_s,
        "final_pose": [round(v, 4) for v in final_pose],
        "distance_m": round(_path_length(result.path), 3),
        "path": result.path,
        "world": backend_info,
        "params": ctx.params,
        "events": ctx.events,
        "obstacles": list(ctx.obstacles.values()),
        "photos": photos_of(ctx.events),
        "gas_readings": gas_readings_of(ctx.events, result.path, gas_unit(ctx)),
        "logs": logs_of(ctx.events),
        **ctx.report_extra,
        **(extra or {}),
    }


def photos_of(events: list[Event]) -> list[Photo]:
    """Every photo the run took (``photo`` events): file, target, pose, node, time.

    Point targets are here as well as obstacles, which also carry their ``photo``."""
    photos: list[Photo] = []
    for event in events:
        if event.get("type") == "photo":
            detail = event.get("detail") or {}
            photos.append(
                {
                    "t": event.get("t"),
                    "node": event.get("node"),
                    "photo": detail.get("photo"),
                    "target": detail.get("target"),
                    "pose": detail.get("pose"),
                }
            )
    return photos


def gas_unit(ctx: MissionContext) -> str:
    """The unit of the robot's gas detector as its backend states it (``%LEL`` when it
    says nothing: the backend SDK's default, and the simulator's unit)."""
    backend = getattr(ctx, "backend", None)
    snapshot = getattr(backend, "snapshot", None) or {}
    gas = snapshot.get("gas") if isinstance(snapshot, dict) else None
    unit = gas.get("unit") if isinstance(gas, dict) else None
    return str(unit) if unit else "%LEL"


def gas_readings_of(
    events: list[Event], path: list[list[float]], unit: str = "%LEL"
) -> list[GasCheck]:
    """Every ``gas_check`` result (mean, std, n, above, threshold, in ``unit``) with where
    the robot was then: the estimated pose of the last path sample at or before it."""
    readings: list[GasCheck] = []
    for event in events:
        if event.get("type") != "gas_check":
            continue
        detail = dict(event.get("detail") or {})
        reading = {
            "t": event.get("t"),
            "node": event.get("node"),
            "at": _pose_at(path, event.get("t")),
            "unit": unit,
            **detail,
        }
        readings.append(cast(GasCheck, reading))  # the check's keys: the event's detail
    return readings


def logs_of(events: list[Event], levels: tuple[str, ...] = ("warn", "error")) -> list[LogLine]:
    """The mission's ``log`` lines at ``levels`` (warn and error): t, node, level, message."""
    lines = [
        {"t": e.get("t"), "node": e.get("node"), **(e.get("detail") or {})}
        for e in events
        if e.get("type") == "log" and (e.get("detail") or {}).get("level") in levels
    ]
    return cast(list[LogLine], lines)  # level and message: the log event's detail


def _pose_at(path: list[list[float]], t: Any) -> list[float] | None:
    if not isinstance(t, (int, float)) or not path:
        return None
    before = [p for p in path if p and p[0] <= t + 1e-9]
    sample = before[-1] if before else path[0]
    return [round(float(v), 3) for v in sample[1:3]]


def write_report(directory: Path, report: Report) -> Path:
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "report.json"
    tmp = path.with_suffix(".tmp")
    try:
        tmp.write_text(json.dumps(report, indent=1, default=str))
        tmp.replace(path)
    except OSError:
        tmp.unlink(missing_ok=True)  # a full disk keeps the last whole report, if any
        raise
    return path


def _path_length(path: list[list[float]]) -> float:
    return sum(math.hypot(b[1] - a[1], b[2] - a[2]) for a, b in zip(path, path[1:], strict=False))
