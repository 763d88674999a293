"""``heatmap.png``: the gas concentration over the report's map.

The map under the gas mean (``cv2.COLORMAP_TURBO``, alpha growing with the value, only
where readings were taken near enough to be data) or, without a mean grid, the raw
readings as dots; the source estimate with its 2-sigma ellipse, the IR leak estimate,
the detectors and a colour bar. The frame and markers: :mod:`eva_missions.report.canvas`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from eva_missions.gridmap import GridMap
from eva_missions.report.canvas import (
    COLOUR_BAR_MARGIN,
    HALO_COLOUR,
    HEAT_COLORMAP,
    IR_COLOUR,
    LINE,
    SOURCE_COLOUR,
    TEXT_COLOUR,
    Bounds,
    Colour,
    MapCanvas,
    Pixel,
    RenderInfo,
    draw_detectors,
    draw_label,
    draw_path,
    draw_symbol,
    new_canvas,
    picture_title,
    put_text,
    write_png,
)
from eva_missions.report.model import (
    as_dict,
    as_float,
    as_list,
    detectors,
    ellipse_axes,
    has_gas,
    load_map,
    path_xy,
    readings_array,
)


def load_heatmap(report: dict[str, Any], directory: Path) -> np.ndarray | None:
    """The gas mean grid (rows = y from ymin upward) named by the report, or None when
    it is missing, outside ``directory`` or not a finite 2-D numeric array."""
    gas = as_dict(report.get("gas"))
    name = as_dict(gas.get("map")).get("heatmap") or gas.get("heatmap")
    if not isinstance(name, str) or not name:
        return None
    path = (directory / name).resolve()
    if not path.is_relative_to(directory.resolve()) or not path.is_file():
        return None
    try:
        grid = np.load(path, allow_pickle=False)
    except (OSError, ValueError):
        return None
    if grid.ndim != 2 or grid.size == 0 or not np.issubdtype(grid.dtype, np.number):
        return None
    grid = grid.astype(float)
    return np.where(np.isfinite(grid), grid, 0.0)


def _gas_vmax(gas_map: dict[str, Any], grid: np.ndarray | None, readings: np.ndarray) -> float:
    candidates = [as_float(gas_map.get("max_mean")) or 0.0]
    if grid is not None:
        candidates.append(float(grid.max()))
    if len(readings):
        candidates.append(float(readings[:, 2].max()))
    return max(max(candidates), 1e-9)


@dataclass
class GasGrid:
    """The gas mean grid ``values[iy, ix]`` (row 0 = ymin) over ``bounds``; cells are
    ``cx`` x ``cy`` metres. ``support``: cells near enough to a reading to be data
    (None: unknown, all drawn), because DM+V fills cells without readings with the
    average of all readings, which would paint the whole room."""

    values: np.ndarray
    bounds: Bounds
    cx: float
    cy: float
    support: np.ndarray | None = None

    def cells(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unclipped cell indices (ix, iy) of map coordinates."""
        return (
            np.floor((np.asarray(x) - self.bounds[0]) / self.cx).astype(int),
            np.floor((np.asarray(y) - self.bounds[2]) / self.cy).astype(int),
        )

    def set_support(self, readings: np.ndarray, reach: float) -> None:
        """Support = cells whose centre lies within ``reach`` m of a reading's cell."""
        ny, nx = self.values.shape
        ix, iy = self.cells(readings[:, 0], readings[:, 1])
        ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
        if not np.any(ok):
            return
        far = np.ones((ny, nx), np.uint8)
        far[iy[ok], ix[ok]] = 0
        distance = cv2.distanceTransform(far, cv2.DIST_L2, 5) * min(self.cx, self.cy)
        self.support = distance <= reach


def gas_grid(report: dict[str, Any], directory: Path) -> GasGrid | None:
    """The report's gas mean grid with its support, or None without a usable one."""
    values = load_heatmap(report, directory)
    gas_map = as_dict(as_dict(report.get("gas")).get("map"))
    given = [as_float(b) for b in as_list(gas_map.get("bounds"))]
    bounds = [b for b in given if b is not None]
    if (
        values is None
        or len(given) != 4
        or len(bounds) != 4
        or not (bounds[1] > bounds[0] and bounds[3] > bounds[2])
    ):
        return None
    ny, nx = values.shape
    cell = as_float(gas_map.get("cell"))
    cell = cell if cell is not None and cell > 0 else None
    grid = GasGrid(
        values,
        (bounds[0], bounds[1], bounds[2], bounds[3]),
        cell or (bounds[1] - bounds[0]) / nx,
        cell or (bounds[3] - bounds[2]) / ny,
    )
    readings = readings_array(report)
    if len(readings):
        width = as_float(gas_map.get("kernel_width"))
        # Kernel DM+V confidence falls off past ~2.5 kernel widths from the readings.
        grid.set_support(readings, 2.5 * width if width and width > 0 else 0.5)
    return grid


def _heat_layer(canvas: MapCanvas, grid: GasGrid, vmax: float) -> None:
    """Blend the gas mean over the plot: on known map cells with support; walls stay."""
    ny, nx = grid.values.shape
    xs, ys = canvas.pixel_centres()
    gx, _ = grid.cells(xs, np.full_like(xs, grid.bounds[2]))
    _, gy = grid.cells(np.full_like(ys, grid.bounds[0]), ys)
    inside = ((gy >= 0) & (gy < ny))[:, None] & ((gx >= 0) & (gx < nx))[None, :]
    rows, cols = np.clip(gy, 0, ny - 1)[:, None], np.clip(gx, 0, nx - 1)[None, :]
    if grid.support is not None:
        inside &= grid.support[rows, cols]
    if canvas.known_mask is not None:
        inside &= canvas.known_mask
    level = np.clip(grid.values[rows, cols] / vmax, 0.0, 1.0)
    colours = cv2.applyColorMap(np.round(level * 255).astype(np.uint8), HEAT_COLORMAP)
    # Low concentrations faint, high ones nearly opaque: the plume stands out.
    alpha = (0.2 + 0.65 * level)[..., None] * inside[..., None]
    plot = canvas.plot
    plot[:] = np.round(plot * (1.0 - alpha) + colours * alpha).astype(np.uint8)
    canvas.restore_walls()


def _draw_readings(canvas: MapCanvas, readings: np.ndarray, vmax: float) -> None:
    pixels = canvas.world_to_pixels(readings[:, :2])
    levels = np.round(np.clip(readings[:, 2] / vmax, 0, 1) * 255).astype(np.uint8)
    colours = cv2.applyColorMap(levels.reshape(-1, 1), HEAT_COLORMAP).reshape(-1, 3)
    for (px, py), colour in zip(pixels, colours, strict=True):
        cv2.circle(canvas.image, (int(px), int(py)), 4, TEXT_COLOUR, -1, LINE)
        cv2.circle(canvas.image, (int(px), int(py)), 3, tuple(int(c) for c in colour), -1, LINE)


def _draw_estimate(
    canvas: MapCanvas, estimate: dict[str, Any], kind: str, colour: Colour, label: str
) -> Pixel | None:
    x, y = as_float(estimate.get("x")), as_float(estimate.get("y"))
    if x is None or y is None:
        return None
    px = canvas.world_to_pixel(x, y)
    axes = ellipse_axes(estimate)
    if axes is not None:
        size = (canvas.metres(axes[0]), canvas.metres(axes[1]))
        # cv2 angles turn clockwise on screen (image y points down): negate map CCW angle.
        cv2.ellipse(canvas.image, px, size, -axes[2], 0, 360, HALO_COLOUR, 5, LINE)
        cv2.ellipse(canvas.image, px, size, -axes[2], 0, 360, colour, 2, LINE)
    draw_symbol(canvas.image, kind, px)
    draw_label(canvas.image, label, px, colour)
    return px


def _draw_colour_bar(canvas: MapCanvas, vmax: float) -> None:
    x0 = canvas.left + canvas.plot_width + 24
    y0, h = canvas.top + 20, min(canvas.plot_height - 40, 420)
    ramp = np.linspace(255, 0, h).round().astype(np.uint8).reshape(-1, 1)
    bar = cv2.applyColorMap(ramp, HEAT_COLORMAP)
    canvas.image[y0 : y0 + h, x0 : x0 + 18] = bar  # (h, 1, 3) broadcasts across the width
    cv2.rectangle(canvas.image, (x0 - 1, y0 - 1), (x0 + 18, y0 + h), TEXT_COLOUR, 1)
    for frac in (0.0, 0.5, 1.0):
        py = y0 + round((1.0 - frac) * (h - 1))
        put_text(canvas.image, f"{frac * vmax:.3g}", (x0 + 24, py + 5), 0.42)
    put_text(canvas.image, "gas mean", (x0 - 6, y0 - 8), 0.45)


def render_heatmap(
    report: dict[str, Any], directory: Path, gridmap: GridMap | None = None
) -> RenderInfo | None:
    """Draw ``directory/heatmap.png`` when the report has gas data (else None).

    The mean comes from ``gas.map.heatmap`` (an ``.npy`` file in ``directory`` over
    ``gas.map.bounds``); without it, the raw ``gas.readings`` are drawn as dots.
    """
    if not has_gas(report):
        return None
    gridmap = gridmap if gridmap is not None else load_map(report, directory)
    gas = as_dict(report.get("gas"))
    gas_map = as_dict(gas.get("map"))
    grid = gas_grid(report, directory)
    readings = readings_array(report)
    vmax = _gas_vmax(gas_map, grid.values if grid is not None else None, readings)
    source, ir_leak = as_dict(gas_map.get("source")), as_dict(gas.get("ir_leak"))
    legend = [
        item
        for item in (
            ("reading", "reading") if grid is None and len(readings) else None,
            ("source", "source estimate") if source else None,
            ("ellipse", "2-sigma uncertainty") if source or ir_leak else None,
            ("ir", "IR leak estimate") if ir_leak else None,
            ("detector", "gas detector: level") if detectors(report) else None,
        )
        if item is not None
    ]
    canvas = new_canvas(report, gridmap, legend, right=COLOUR_BAR_MARGIN)
    canvas.draw_header(picture_title(report, "Gas map"))
    if grid is not None:
        _heat_layer(canvas, grid, vmax)
    elif len(readings):
        _draw_readings(canvas, readings, vmax)
    draw_path(canvas, path_xy(report), (110, 110, 110), 1)
    info = RenderInfo(directory / "heatmap.png", canvas)
    info.detector_pixels = draw_detectors(canvas, report)
    info.ir_leak_pixel = _draw_estimate(canvas, ir_leak, "ir", IR_COLOUR, "IR leak")
    info.source_pixel = _draw_estimate(canvas, source, "source", SOURCE_COLOUR, "source")
    _draw_colour_bar(canvas, vmax)
    canvas.draw_legend(legend)
    write_png(info.image_path, canvas.image)
    return info
