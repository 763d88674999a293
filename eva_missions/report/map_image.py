"""``map.png``: the run drawn on the report's map.

Free / occupied / unknown cells, 1 m grid lines, the estimated path (``PATH_COLOUR``
polyline), start (green disc), dock (orange square), final pose, visited checkpoints
(filled discs), skipped checkpoints (red crosses), obstacles (outline polygon, or a circle
of the reported size without one, and an ``OBSTACLE_COLOUR`` disc with the id), gas
detectors with their last level, photographed targets (``PHOTO_COLOUR``) and
``gas_check`` readings where they were taken (``GAS_BELOW_COLOUR`` / ``GAS_ABOVE_COLOUR``
squares labelled with the mean). Colours and the frame: :mod:`eva_missions.report.canvas`.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cv2
import numpy as np

from eva_missions.gridmap import GridMap
from eva_missions.report.canvas import (
    GAS_ABOVE_COLOUR,
    GAS_BELOW_COLOUR,
    LINE,
    OBSTACLE_COLOUR,
    OUTLINE_COLOUR,
    PATH_COLOUR,
    MapCanvas,
    Pixel,
    RenderInfo,
    draw_detectors,
    draw_label,
    draw_path,
    draw_symbol,
    new_canvas,
    picture_title,
    write_png,
)
from eva_missions.report.model import (
    as_dict,
    as_float,
    as_list,
    as_point,
    detectors,
    gas_points,
    load_map,
    obstacle_id,
    obstacle_point,
    path_xy,
    photo_points,
)


def _draw_obstacle_shapes(canvas: MapCanvas, report: dict[str, Any]) -> None:
    """Outline polygons (or a circle of the reported size), under every marker."""
    for obstacle in as_list(report.get("obstacles")):
        obstacle = as_dict(obstacle)
        centre = obstacle_point(obstacle)
        outline = [p for p in (as_point(q) for q in as_list(obstacle.get("outline"))) if p]
        if len(outline) >= 2:
            poly = canvas.world_to_pixels(np.array(outline))
            cv2.polylines(canvas.image, [poly.reshape(-1, 1, 2)], True, OUTLINE_COLOUR, 2, LINE)
        elif centre is not None and (size := as_float(obstacle.get("size"))) and size > 0:
            cv2.circle(
                canvas.image,
                canvas.world_to_pixel(*centre),
                canvas.metres(size / 2),
                OUTLINE_COLOUR,
                2,
                LINE,
            )


def _draw_obstacle_markers(canvas: MapCanvas, report: dict[str, Any]) -> dict[str, Pixel]:
    drawn: dict[str, Pixel] = {}
    for index, obstacle in enumerate(as_list(report.get("obstacles"))):
        obstacle = as_dict(obstacle)
        centre = obstacle_point(obstacle)
        if centre is None:
            continue
        px = canvas.world_to_pixel(*centre)
        draw_symbol(canvas.image, "obstacle", px)
        drawn[obstacle_id(obstacle, index)] = px
    for ident, px in drawn.items():  # labels last, so no marker hides one
        draw_label(canvas.image, ident, px, OBSTACLE_COLOUR)
    return drawn


def _draw_checkpoints(canvas: MapCanvas, report: dict[str, Any]) -> dict[str, list[Pixel]]:
    checkpoints = as_dict(report.get("checkpoints"))
    visited = [
        canvas.world_to_pixel(*p)
        for p in (as_point(q) for q in as_list(checkpoints.get("visited")))
        if p
    ]
    skipped = [
        canvas.world_to_pixel(*p)
        for p in (as_point(as_dict(s).get("point")) for s in as_list(checkpoints.get("skipped")))
        if p
    ]
    for px in visited:
        draw_symbol(canvas.image, "visited", px)
    for px in skipped:
        draw_symbol(canvas.image, "skipped", px)
    return {"visited": visited, "skipped": skipped}


def _draw_pose(canvas: MapCanvas, value: Any, kind: str, label: str | None) -> Pixel | None:
    point = as_point(value)
    if point is None:
        return None
    yaw = as_float(value[2]) if len(value) > 2 else None
    px = canvas.world_to_pixel(*point)
    draw_symbol(canvas.image, kind, px, canvas.px_per_m, yaw)
    if label:
        draw_label(canvas.image, label, px)
    return px


def _map_legend(report: dict[str, Any], xy: np.ndarray) -> list[tuple[str, str]]:
    world = as_dict(report.get("world"))
    checkpoints = as_dict(report.get("checkpoints"))
    items = [
        ("path", "estimated path") if len(xy) else None,
        ("start", "start") if as_point(world.get("start")) else None,
        ("dock", "dock") if as_point(world.get("dock")) else None,
        ("final", "final pose") if as_point(report.get("final_pose")) else None,
        ("visited", "checkpoint visited") if as_list(checkpoints.get("visited")) else None,
        ("skipped", "checkpoint skipped") if as_list(checkpoints.get("skipped")) else None,
        ("obstacle", "obstacle (id)") if as_list(report.get("obstacles")) else None,
        ("outline", "obstacle outline") if as_list(report.get("obstacles")) else None,
        ("detector", "gas detector: level") if detectors(report) else None,
        ("photo", "photo target") if photo_points(report) else None,
        *_gas_legend(report),
    ]
    return [item for item in items if item is not None]


def _gas_legend(report: dict[str, Any]) -> list[tuple[str, str] | None]:
    readings = [r for _, r in gas_points(report)]
    unit = next((str(r["unit"]) for r in readings if r.get("unit")), "")
    return [
        ("gas_below", f"gas check below threshold ({unit})")
        if any(not r.get("above") for r in readings)
        else None,
        ("gas_above", f"gas check above threshold ({unit})")
        if any(r.get("above") for r in readings)
        else None,
    ]


def _draw_photos(canvas: MapCanvas, report: dict[str, Any]) -> list[Pixel]:
    drawn = []
    for point in photo_points(report):
        px = canvas.world_to_pixel(*point)
        draw_symbol(canvas.image, "photo", px)
        drawn.append(px)
    return drawn


def _draw_gas_readings(canvas: MapCanvas, report: dict[str, Any]) -> list[Pixel]:
    """Each gas_check where it was taken, coloured by its threshold, labelled with its mean."""
    drawn = []
    for point, reading in gas_points(report):
        px = canvas.world_to_pixel(*point)
        draw_symbol(canvas.image, "gas_above" if reading.get("above") else "gas_below", px)
        draw_label(
            canvas.image,
            f"{as_float(reading['mean']):.1f}",
            px,
            GAS_ABOVE_COLOUR if reading.get("above") else GAS_BELOW_COLOUR,
        )
        drawn.append(px)
    return drawn


def render_map(
    report: dict[str, Any], directory: Path, gridmap: GridMap | None = None
) -> RenderInfo:
    """Draw ``directory/map.png`` (see the module docstring) and say where things are.

    gridmap: the map to draw on; None loads it with :func:`load_map`.
    """
    gridmap = gridmap if gridmap is not None else load_map(report, directory)
    xy = path_xy(report)
    canvas = new_canvas(report, gridmap, _map_legend(report, xy))
    canvas.draw_header(picture_title(report, "Mission map"))
    world = as_dict(report.get("world"))
    _draw_obstacle_shapes(canvas, report)
    info = RenderInfo(directory / "map.png", canvas)
    info.path_pixels = draw_path(canvas, xy, PATH_COLOUR, 3)
    info.checkpoint_pixels = _draw_checkpoints(canvas, report)
    info.detector_pixels = draw_detectors(canvas, report)
    info.dock_pixel = _draw_pose(canvas, world.get("dock"), "dock", "dock")
    info.start_pixel = _draw_pose(canvas, world.get("start"), "start", None)
    info.final_pixel = _draw_pose(canvas, report.get("final_pose"), "final", None)
    # photos and readings under the obstacle markers: a photographed obstacle stays an
    # obstacle on the map (its photo marker sits at the same point)
    info.photo_pixels = _draw_photos(canvas, report)
    info.gas_pixels = _draw_gas_readings(canvas, report)
    info.obstacle_pixels = _draw_obstacle_markers(canvas, report)
    canvas.draw_legend(_map_legend(report, xy))
    write_png(info.image_path, canvas.image)
    return info
