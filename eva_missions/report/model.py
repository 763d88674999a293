"""What a mission report says: tolerant readers of ``report.json``'s fields.

The report is data from a run: every field may be missing or malformed (a report of an
older version, a hand-edited file, a run that ended half-way). Each reader here returns
what it could make of a field and nothing for the rest (None, an empty list or dict, or
the rows that are well formed), so that what is missing is simply not drawn or shown.
Positions are map coordinates in metres (x to the right, y up).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from eva_missions.gridmap import GridMap, MapError

REPO_ROOT = Path(__file__).resolve().parents[2]


def as_float(value: Any) -> float | None:
    """A finite number as float; anything else (bool, str, NaN, None) is None."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def as_point(value: Any) -> tuple[float, float] | None:
    """``[x, y, ...]`` as (x, y), or None when it is not two finite numbers."""
    if not isinstance(value, list | tuple) or len(value) < 2:
        return None
    x, y = as_float(value[0]), as_float(value[1])
    return None if x is None or y is None else (x, y)


def as_dict(value: Any) -> dict[str, Any]:
    return value if isinstance(value, dict) else {}


def as_list(value: Any) -> list[Any]:
    return value if isinstance(value, list) else []


def path_xy(report: dict[str, Any]) -> np.ndarray:
    """The report's path ``[[t, x, y, yaw], ...]`` as an (N, 2) array of map points."""
    rows = [
        as_point(row[1:3])
        for row in as_list(report.get("path"))
        if isinstance(row, list | tuple) and len(row) >= 3
    ]
    points = [p for p in rows if p is not None]
    return np.array(points, dtype=float).reshape(-1, 2)


def obstacle_point(obstacle: dict[str, Any]) -> tuple[float, float] | None:
    x, y = as_float(obstacle.get("x")), as_float(obstacle.get("y"))
    return None if x is None or y is None else (x, y)


def obstacle_id(obstacle: dict[str, Any], index: int) -> str:
    value = obstacle.get("id")
    return str(value) if value is not None else f"#{index + 1}"


def detector_levels(report: dict[str, Any]) -> dict[str, float]:
    """Last level per detector id, from ``gas.detectors``."""
    levels: dict[str, float] = {}
    for det in as_list(as_dict(report.get("gas")).get("detectors")):
        level = as_float(as_dict(det).get("level"))
        if level is not None and as_dict(det).get("id") is not None:
            levels[str(det["id"])] = level
    return levels


def detectors(report: dict[str, Any]) -> list[tuple[str, tuple[float, float], float | None]]:
    """(id, position, last level or None) of every detector the report knows of."""
    levels = detector_levels(report)
    found: dict[str, tuple[float, float]] = {}
    sources = [
        as_list(as_dict(report.get("world")).get("gas_detectors")),
        as_list(as_dict(report.get("gas")).get("detectors")),
    ]
    for entries in sources:
        for det in entries:
            det = as_dict(det)
            point = as_point(det.get("position"))
            if point is not None and det.get("id") is not None:
                found.setdefault(str(det["id"]), point)
    return [(ident, point, levels.get(ident)) for ident, point in found.items()]


def has_gas(report: dict[str, Any]) -> bool:
    """Whether the report holds anything a heatmap can show."""
    gas = as_dict(report.get("gas"))
    gas_map = as_dict(gas.get("map"))
    return bool(
        gas_map.get("heatmap")
        or gas.get("heatmap")
        or as_list(gas.get("readings"))
        or as_dict(gas_map.get("source"))
        or as_dict(gas.get("ir_leak"))
    )


def load_map(report: dict[str, Any], directory: Path | None = None) -> GridMap | None:
    """The report's map: ``world.map`` (the backend's map as sent on the wire, or an
    older report's file path), else ``worlds/<world>/map.yaml`` of this repository, else
    None (the pictures are then drawn without a map)."""
    world = as_dict(report.get("world"))
    if isinstance(world.get("map"), dict):  # the map as the backend sent it
        try:
            return GridMap.from_wire(world["map"])
        except MapError:
            pass
    candidates: list[Path] = []
    if isinstance(world.get("map"), str) and world["map"]:
        given = Path(world["map"])
        candidates.append(given)
        if not given.is_absolute() and directory is not None:
            candidates.append(directory / given)
    name = world.get("world")
    # The name is data: only a plain directory name may pick a repository world.
    if isinstance(name, str) and name and Path(name).name == name and name not in (".", ".."):
        candidates.append(REPO_ROOT / "worlds" / name / "map.yaml")
    for candidate in candidates:
        if candidate.is_file():
            try:
                return GridMap.load(candidate)
            except MapError:
                continue
    return None


def photo_points(report: dict[str, Any]) -> list[tuple[float, float]]:
    points = [as_point(as_dict(p).get("target")) for p in as_list(report.get("photos"))]
    return [p for p in points if p is not None]


def gas_points(report: dict[str, Any]) -> list[tuple[tuple[float, float], dict[str, Any]]]:
    found = []
    for reading in as_list(report.get("gas_readings")):
        reading = as_dict(reading)
        point = as_point(reading.get("at"))
        if point is not None and as_float(reading.get("mean")) is not None:
            found.append((point, reading))
    return found


def readings_array(report: dict[str, Any]) -> np.ndarray:
    """``gas.readings`` as an (N, 3) array of finite (x, y, value) rows."""
    rows = [
        r
        for r in as_list(as_dict(report.get("gas")).get("readings"))
        if isinstance(r, list | tuple)
        and len(r) >= 3
        and all(as_float(v) is not None for v in r[:3])
    ]
    return np.array([r[:3] for r in rows], dtype=float).reshape(-1, 3)


def ellipse_axes(
    estimate: dict[str, Any], sigmas: float = 2.0
) -> tuple[float, float, float] | None:
    """``sigmas``-sigma semi-axes (major, minor, m) and major-axis angle (deg, CCW from
    +x) of an estimate with ``std_major/std_minor/angle_deg`` or a 2x2 ``cov``."""
    major, minor = as_float(estimate.get("std_major")), as_float(estimate.get("std_minor"))
    angle = as_float(estimate.get("angle_deg"))
    if major is not None and minor is not None and angle is not None:
        return sigmas * major, sigmas * minor, angle
    try:
        cov = np.array(estimate.get("cov"), dtype=float)
    except (TypeError, ValueError):
        return None
    if cov.shape != (2, 2) or not np.all(np.isfinite(cov)):
        return None
    vals, vecs = np.linalg.eigh((cov + cov.T) / 2)
    vals = np.sqrt(np.clip(vals, 0.0, None))
    angle = math.degrees(math.atan2(vecs[1, 1], vecs[0, 1]))
    # An axis has no direction: fold into (-90, 90] as the gas map's own records do.
    angle = angle - 180.0 if angle > 90.0 else angle + 180.0 if angle <= -90.0 else angle
    return sigmas * float(vals[1]), sigmas * float(vals[0]), angle
