"""The picture frame of a report's map images, and the markers drawn on them (OpenCV).

A :class:`MapCanvas` holds the report's occupancy map cropped to its known area
(``GridMap.known_bounds()``) plus ``CROP_MARGIN_M``, at ``PX_PER_M`` (160 px per metre =
8 px per 5 cm map cell, about 1250 px wide for the 7 m VG12 room; the scale is written on
the picture), inside a frame that holds the title, the metre axis labels, the legend and
(heatmap) a colour bar. Map coordinates: x to the right, y up; image rows grow downwards,
so ``MapCanvas.world_to_pixel`` flips y.

Colours are the BGR module constants, so tests can look for them; the centre pixel of
every filled marker (:func:`draw_symbol`) keeps the marker's own colour. A render returns
a :class:`RenderInfo` with the pixel positions of what it drew.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from eva_missions.gridmap import OCCUPIED, UNKNOWN, GridMap
from eva_missions.report.model import (
    as_dict,
    as_list,
    as_point,
    detectors,
    obstacle_point,
    path_xy,
)

Bounds = tuple[float, float, float, float]
Pixel = tuple[int, int]
Colour = tuple[int, int, int]

PX_PER_M = 160.0  # 8 px per 0.05 m map cell
MAX_PLOT_PX = 2400  # largest plot side; bigger areas get a smaller scale
CROP_MARGIN_M = 0.3
MARGIN_LEFT, MARGIN_RIGHT, MARGIN_TOP, MARGIN_BOTTOM = 64, 28, 64, 44
COLOUR_BAR_MARGIN = 120  # right margin of the heatmap, for the colour bar
LEGEND_ROW_PX = 26
LEGEND_FONT = 0.5

# Colours, BGR.
FREE_COLOUR: Colour = (255, 255, 255)
UNKNOWN_COLOUR: Colour = (215, 215, 215)
OCCUPIED_COLOUR: Colour = (45, 45, 45)
FRAME_COLOUR: Colour = (245, 245, 245)
GRID_COLOUR: Colour = (236, 222, 200)
TEXT_COLOUR: Colour = (30, 30, 30)
PATH_COLOUR: Colour = (214, 112, 0)
START_COLOUR: Colour = (40, 160, 40)
DOCK_COLOUR: Colour = (0, 140, 255)
FINAL_COLOUR: Colour = (120, 40, 0)
VISITED_COLOUR: Colour = (150, 120, 0)
SKIPPED_COLOUR: Colour = (30, 30, 220)
OBSTACLE_COLOUR: Colour = (170, 0, 200)
OUTLINE_COLOUR: Colour = (200, 60, 220)
DETECTOR_COLOUR: Colour = (0, 90, 160)
SOURCE_COLOUR: Colour = (0, 0, 0)
IR_COLOUR: Colour = (200, 0, 200)
HALO_COLOUR: Colour = (255, 255, 255)
GAS_BELOW_COLOUR: Colour = (60, 170, 60)  # a gas_check reading below its threshold
GAS_ABOVE_COLOUR: Colour = (0, 0, 255)  # ... above it
PHOTO_COLOUR: Colour = (160, 90, 0)  # a photographed target
HEAT_COLORMAP = cv2.COLORMAP_TURBO

FONT = cv2.FONT_HERSHEY_SIMPLEX
LINE = cv2.LINE_AA


def _data_points(report: dict[str, Any]) -> np.ndarray:
    """Every map point the report mentions, (N, 2); used to frame a map-less render."""
    world = as_dict(report.get("world"))
    checkpoints = as_dict(report.get("checkpoints"))
    points = [
        as_point(world.get("start")),
        as_point(world.get("dock")),
        as_point(report.get("final_pose")),
    ]
    points += [obstacle_point(as_dict(o)) for o in as_list(report.get("obstacles"))]
    points += [as_point(p) for p in as_list(checkpoints.get("visited"))]
    points += [as_point(as_dict(s).get("point")) for s in as_list(checkpoints.get("skipped"))]
    points += [p for _, p, _ in detectors(report)]
    found = np.array([p for p in points if p is not None], dtype=float).reshape(-1, 2)
    return np.vstack([found, path_xy(report)])


def plot_bounds(report: dict[str, Any], gridmap: GridMap | None) -> Bounds:
    """Area to draw: the map's known area (grown to take in data drawn off it, within
    the grid) or, without a map, the data; plus ``CROP_MARGIN_M`` on every side."""
    points = _data_points(report)
    if gridmap is not None and np.any(gridmap.known):
        xmin, xmax, ymin, ymax = gridmap.known_bounds()
        ex = gridmap.extent()
        inside = points[
            (points[:, 0] >= ex[0])
            & (points[:, 0] <= ex[1])
            & (points[:, 1] >= ex[2])
            & (points[:, 1] <= ex[3])
        ]
        if len(inside):
            xmin, ymin = min(xmin, inside[:, 0].min()), min(ymin, inside[:, 1].min())
            xmax, ymax = max(xmax, inside[:, 0].max()), max(ymax, inside[:, 1].max())
    elif len(points):
        xmin, ymin = points.min(axis=0)
        xmax, ymax = points.max(axis=0)
    else:
        xmin, xmax, ymin, ymax = -1.0, 1.0, -1.0, 1.0
    m = CROP_MARGIN_M
    return (float(xmin) - m, float(xmax) + m, float(ymin) - m, float(ymax) + m)


def fitted_scale(bounds: Bounds, px_per_m: float = PX_PER_M) -> float:
    """``px_per_m``, or less for a huge area (a map-less report with far-apart points),
    so that the plot's longest side stays within MAX_PLOT_PX."""
    xmin, xmax, ymin, ymax = bounds
    return min(px_per_m, MAX_PLOT_PX / max(xmax - xmin, ymax - ymin, 1e-6))


def plot_width(bounds: Bounds, px_per_m: float) -> int:
    return max(1, math.ceil((bounds[1] - bounds[0]) * px_per_m))


def fill(image: np.ndarray, colour: Colour) -> None:
    """``image[:] = colour``, row by row: numpy broadcasts a 3-value colour over a
    million pixels several times slower than it copies whole rows."""
    image[:] = np.tile(np.asarray(colour, np.uint8), (image.shape[1], 1))


def _gather(grid: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """``grid[np.ix_(rows, cols)]`` (also for a colour grid), as two ``take``s, which
    are several times faster than the one fancy index."""
    return np.take(np.take(grid, rows, axis=0), cols, axis=1)


# Colour by grid cell value (as uint8): OCCUPIED and UNKNOWN their own, all else free.
_CELL_COLOURS = np.array([FREE_COLOUR] * 256, np.uint8)
_CELL_COLOURS[np.uint8(OCCUPIED)] = OCCUPIED_COLOUR
_CELL_COLOURS[np.int8(UNKNOWN).view(np.uint8)] = UNKNOWN_COLOUR


@dataclass
class MapCanvas:
    """An image of the map area ``bounds`` at ``px_per_m`` inside a frame of margins.

    Pixel ``(px, py)`` of the plot area covers map x in
    ``[xmin + i/s, xmin + (i+1)/s)`` with ``i = px - left`` and y in
    ``(ymax - (j+1)/s, ymax - j/s]`` with ``j = py - top`` (s = px_per_m).
    """

    bounds: Bounds
    px_per_m: float = PX_PER_M
    left: int = MARGIN_LEFT
    top: int = MARGIN_TOP
    right: int = MARGIN_RIGHT
    bottom: int = MARGIN_BOTTOM
    image: np.ndarray = field(init=False, repr=False)
    occupied_mask: np.ndarray | None = field(init=False, default=None, repr=False)
    known_mask: np.ndarray | None = field(init=False, default=None, repr=False)

    def __post_init__(self) -> None:
        self.px_per_m = fitted_scale(self.bounds, self.px_per_m)
        self.image = np.empty(
            (
                self.top + self.plot_height + self.bottom,
                self.left + self.plot_width + self.right,
                3,
            ),
            np.uint8,
        )
        fill(self.image, FRAME_COLOUR)
        fill(self.plot, UNKNOWN_COLOUR)

    @property
    def plot_width(self) -> int:
        return plot_width(self.bounds, self.px_per_m)

    @property
    def plot_height(self) -> int:
        return max(1, math.ceil((self.bounds[3] - self.bounds[2]) * self.px_per_m))

    @property
    def plot(self) -> np.ndarray:
        """View of the image's plot area."""
        return self.image[
            self.top : self.top + self.plot_height, self.left : self.left + self.plot_width
        ]

    def world_to_pixel(self, x: float, y: float) -> Pixel:
        """Image pixel ``(px, py)`` (column, row) that shows map point (x, y)."""
        px = self.left + math.floor((x - self.bounds[0]) * self.px_per_m)
        py = self.top + math.floor((self.bounds[3] - y) * self.px_per_m)
        return int(px), int(py)

    def world_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Vectorised :meth:`world_to_pixel`: (N, 2) map points -> (N, 2) int32 pixels."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        px = self.left + np.floor((xy[:, 0] - self.bounds[0]) * self.px_per_m)
        py = self.top + np.floor((self.bounds[3] - xy[:, 1]) * self.px_per_m)
        return np.column_stack([px, py]).astype(np.int32)

    def metres(self, length: float) -> int:
        """A map length in pixels (at least 1)."""
        return max(1, round(length * self.px_per_m))

    def pixel_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """Map x of every plot column and map y of every plot row (pixel centres)."""
        s = self.px_per_m
        xs = self.bounds[0] + (np.arange(self.plot_width) + 0.5) / s
        ys = self.bounds[3] - (np.arange(self.plot_height) + 0.5) / s
        return xs, ys

    def draw_map(self, gridmap: GridMap | None) -> None:
        """Map cells as the plot background, then the 1 m grid under the walls."""
        plot = self.plot
        if gridmap is not None:
            xs, ys = self.pixel_centres()
            ix, _ = gridmap.world_to_cell(xs, np.zeros_like(xs))
            _, iy = gridmap.world_to_cell(np.zeros_like(ys), ys)
            # Pixels off the map read the UNKNOWN border of a padded grid: one gather
            # of cells, then one of colours by cell value (the image has a million
            # pixels; per-pixel comparisons would cost more than the gathers).
            padded = np.pad(gridmap.grid, 1, constant_values=UNKNOWN)
            col = np.where((ix >= 0) & (ix < gridmap.width), ix + 1, 0)
            row = np.where((iy >= 0) & (iy < gridmap.height), iy + 1, 0)
            cells = _gather(padded, row, col)
            plot[:] = _gather(_CELL_COLOURS[padded.view(np.uint8)], row, col)
            self.occupied_mask = cells == OCCUPIED
            self.known_mask = cells != UNKNOWN
        else:
            fill(plot, FREE_COLOUR)
        self._draw_grid()

    def restore_walls(self) -> None:
        """Repaint occupied cells over what was blended or drawn on them."""
        if self.occupied_mask is not None:
            self.plot[self.occupied_mask] = OCCUPIED_COLOUR

    def _draw_grid(self) -> None:
        xmin, xmax, ymin, ymax = self.bounds
        img = self.image
        x0, y0 = self.left, self.top
        x1, y1 = x0 + self.plot_width - 1, y0 + self.plot_height - 1
        for k in range(math.ceil(xmin), math.floor(xmax) + 1):
            px, _ = self.world_to_pixel(k, ymin)
            cv2.line(img, (px, y0), (px, y1), GRID_COLOUR, 1)
            put_text(img, f"{k}", (px, y1 + 18), 0.45, anchor="center")
        for k in range(math.ceil(ymin), math.floor(ymax) + 1):
            _, py = self.world_to_pixel(xmin, k)
            cv2.line(img, (x0, py), (x1, py), GRID_COLOUR, 1)
            put_text(img, f"{k}", (x0 - 8, py + 5), 0.45, anchor="right")
        self.restore_walls()
        cv2.rectangle(img, (x0 - 1, y0 - 1), (x1 + 1, y1 + 1), (120, 120, 120), 1)
        put_text(img, "x [m]", (x1, y1 + 36), 0.45, anchor="right")
        put_text(img, "y [m]", (6, y0 - 8), 0.45)

    def draw_header(self, title: str) -> None:
        """Title, scale statement and a 1 m scale bar in the top margin."""
        put_text(self.image, title, (self.left, 24), 0.62, thickness=2)
        cell_px = self.px_per_m * 0.05
        scale = f"scale {self.px_per_m:.0f} px/m ({cell_px:.3g} px per 5 cm cell); grid 1 m"
        put_text(self.image, scale, (self.left, 48), 0.45)
        x1 = self.left + self.plot_width
        bar = self.metres(1.0)
        if x1 - bar > self.left + 480:  # keep clear of the scale text
            cv2.line(self.image, (x1 - bar, 44), (x1, 44), TEXT_COLOUR, 3)
            for px in (x1 - bar, x1):
                cv2.line(self.image, (px, 38), (px, 50), TEXT_COLOUR, 2)
            put_text(self.image, "1 m", (x1 - bar // 2, 34), 0.45, anchor="center")

    def draw_legend(self, items: Sequence[tuple[str, str]]) -> None:
        """Legend rows (``symbol kind``, label) in the bottom margin, wrapped to the
        plot width; the margin was sized by :func:`legend_rows`."""
        y = self.top + self.plot_height + MARGIN_BOTTOM + LEGEND_ROW_PX // 2
        for row in legend_rows(items, self.plot_width):
            x = self.left
            for kind, label in row:
                draw_symbol(self.image, kind, (x + 10, y), self.px_per_m)
                put_text(self.image, label, (x + 26, y + 5), LEGEND_FONT)
                x += _legend_width(label)
            y += LEGEND_ROW_PX


def _legend_width(label: str) -> int:
    (w, _), _ = cv2.getTextSize(ascii_text(label), FONT, LEGEND_FONT, 1)
    return 26 + w + 22


def legend_rows(items: Sequence[tuple[str, str]], width: int) -> list[list[tuple[str, str]]]:
    """Legend items wrapped into rows no wider than ``width`` px."""
    rows: list[list[tuple[str, str]]] = []
    used = width + 1
    for item in items:
        w = _legend_width(item[1])
        if used + w > width and (not rows or rows[-1]):
            rows.append([])
            used = 0
        rows[-1].append(item)
        used += w
    return rows


def new_canvas(
    report: dict[str, Any],
    gridmap: GridMap | None,
    legend: Sequence[tuple[str, str]],
    right: int = MARGIN_RIGHT,
) -> MapCanvas:
    """A canvas framing the report's area, with room for ``legend``, the map drawn."""
    bounds = plot_bounds(report, gridmap)
    scale = fitted_scale(bounds)
    n_rows = len(legend_rows(legend, plot_width(bounds, scale)))
    canvas = MapCanvas(
        bounds,
        px_per_m=scale,
        right=right,
        bottom=MARGIN_BOTTOM + n_rows * LEGEND_ROW_PX + (8 if n_rows else 0),
    )
    canvas.draw_map(gridmap)
    return canvas


def ascii_text(text: str) -> str:
    """OpenCV's Hershey fonts draw ASCII only: replace anything else with '?'."""
    return "".join(c if 32 <= ord(c) < 127 else "?" for c in str(text))


def put_text(
    img: np.ndarray,
    text: str,
    org: Pixel,
    scale: float,
    colour: Colour = TEXT_COLOUR,
    thickness: int = 1,
    anchor: str = "left",
    box: Colour | None = None,
) -> None:
    """Text with its baseline at ``org`` (x = left edge, centre or right edge per
    ``anchor``), optionally on a filled box for legibility over the drawing."""
    text = ascii_text(text)
    (w, h), base = cv2.getTextSize(text, FONT, scale, thickness)
    x = org[0] - (w // 2 if anchor == "center" else w if anchor == "right" else 0)
    if box is not None:
        cv2.rectangle(img, (x - 3, org[1] - h - 3), (x + w + 3, org[1] + base), box, -1)
    cv2.putText(img, text, (x, org[1]), FONT, scale, colour, thickness, LINE)


def draw_symbol(
    img: np.ndarray, kind: str, at: Pixel, px_per_m: float = PX_PER_M, heading: float | None = None
) -> None:
    """One marker of the given kind centred on pixel ``at`` (also used by the legend).

    The centre pixel of every filled marker keeps the marker's own colour, which is how
    the tests find markers in the picture.
    """
    x, y = at
    if kind == "path":
        cv2.line(img, (x - 10, y), (x + 10, y), PATH_COLOUR, 3, LINE)
    elif kind == "start":
        cv2.circle(img, at, 10, HALO_COLOUR, -1, LINE)
        cv2.circle(img, at, 8, START_COLOUR, -1, LINE)
        _heading_tick(img, at, heading, 8, 20, START_COLOUR)
    elif kind == "dock":
        cv2.rectangle(img, (x - 9, y - 9), (x + 9, y + 9), TEXT_COLOUR, -1)
        cv2.rectangle(img, (x - 7, y - 7), (x + 7, y + 7), DOCK_COLOUR, -1)
    elif kind == "final":
        cv2.circle(img, at, 9, FINAL_COLOUR, 2, LINE)
        _heading_tick(img, at, heading, 9, 20, FINAL_COLOUR)
    elif kind == "visited":
        cv2.circle(img, at, 8, HALO_COLOUR, -1, LINE)
        cv2.circle(img, at, 6, VISITED_COLOUR, -1, LINE)
    elif kind == "skipped":
        for dx in (-8, 8):
            cv2.line(img, (x - dx, y - 8), (x + dx, y + 8), HALO_COLOUR, 6, LINE)
        for dx in (-7, 7):
            cv2.line(img, (x - dx, y - 7), (x + dx, y + 7), SKIPPED_COLOUR, 3, LINE)
    elif kind == "obstacle":
        cv2.circle(img, at, 9, HALO_COLOUR, -1, LINE)
        cv2.circle(img, at, 7, OBSTACLE_COLOUR, -1, LINE)
    elif kind == "detector":
        cv2.fillPoly(img, [_triangle(at, 11)], HALO_COLOUR, LINE)
        cv2.fillPoly(img, [_triangle(at, 8)], DETECTOR_COLOUR, LINE)
    elif kind == "source":
        cv2.drawMarker(img, at, HALO_COLOUR, cv2.MARKER_CROSS, 22, 5, LINE)
        cv2.drawMarker(img, at, SOURCE_COLOUR, cv2.MARKER_CROSS, 20, 2, LINE)
    elif kind == "ellipse":
        cv2.ellipse(img, at, (10, 6), -20, 0, 360, HALO_COLOUR, 4, LINE)
        cv2.ellipse(img, at, (10, 6), -20, 0, 360, SOURCE_COLOUR, 2, LINE)
    elif kind == "ir":
        cv2.fillPoly(img, [_diamond(at, 10)], HALO_COLOUR, LINE)
        cv2.fillPoly(img, [_diamond(at, 7)], IR_COLOUR, LINE)
    elif kind in ("gas_below", "gas_above"):
        colour = GAS_ABOVE_COLOUR if kind == "gas_above" else GAS_BELOW_COLOUR
        cv2.rectangle(img, (x - 8, y - 8), (x + 8, y + 8), HALO_COLOUR, -1)
        cv2.rectangle(img, (x - 6, y - 6), (x + 6, y + 6), colour, -1)
    elif kind == "photo":
        cv2.rectangle(img, (x - 10, y - 7), (x + 10, y + 7), HALO_COLOUR, -1)
        cv2.rectangle(img, (x - 8, y - 5), (x + 8, y + 5), PHOTO_COLOUR, -1)
        cv2.circle(img, at, 3, HALO_COLOUR, -1, LINE)
        cv2.circle(img, at, 1, PHOTO_COLOUR, -1, LINE)
    elif kind == "reading":
        cv2.circle(img, at, 3, TEXT_COLOUR, -1, LINE)
    elif kind == "outline":
        cv2.rectangle(img, (x - 8, y - 6), (x + 8, y + 6), OUTLINE_COLOUR, 2, LINE)


def _triangle(at: Pixel, r: int) -> np.ndarray:
    """Upward triangle of circumradius ~r centred on ``at``."""
    x, y = at
    return np.array([[x, y - r], [x - r, y + r * 3 // 4], [x + r, y + r * 3 // 4]], np.int32)


def _diamond(at: Pixel, r: int) -> np.ndarray:
    x, y = at
    return np.array([[x, y - r], [x + r, y], [x, y + r], [x - r, y]], np.int32)


def _heading_tick(
    img: np.ndarray, at: Pixel, heading: float | None, r0: int, r1: int, colour: Colour
) -> None:
    """A heading stroke from radius r0 to r1 (image y is flipped: map yaw is CCW)."""
    if heading is None:
        return
    c, s = math.cos(heading), -math.sin(heading)
    a = (round(at[0] + r0 * c), round(at[1] + r0 * s))
    b = (round(at[0] + r1 * c), round(at[1] + r1 * s))
    cv2.line(img, a, b, colour, 3, LINE)


def draw_label(img: np.ndarray, text: str, at: Pixel, colour: Colour = TEXT_COLOUR) -> None:
    """A small boxed label up and to the right of a marker (clear of its centre)."""
    put_text(img, text, (at[0] + 13, at[1] - 10), 0.52, colour, 1, box=(255, 255, 255))


@dataclass
class RenderInfo:
    """Where a render put things: image pixel ``(px, py)`` per drawn item.

    path_pixels: (N, 2) int32 path vertices, consecutive duplicates removed.
    obstacle_pixels: obstacle id -> centre of its marker.
    checkpoint_pixels: {"visited": [...], "skipped": [...]}.
    """

    image_path: Path
    canvas: MapCanvas
    path_pixels: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), np.int32))
    obstacle_pixels: dict[str, Pixel] = field(default_factory=dict)
    checkpoint_pixels: dict[str, list[Pixel]] = field(default_factory=dict)
    detector_pixels: dict[str, Pixel] = field(default_factory=dict)
    start_pixel: Pixel | None = None
    dock_pixel: Pixel | None = None
    final_pixel: Pixel | None = None
    gas_pixels: list[Pixel] = field(default_factory=list)
    photo_pixels: list[Pixel] = field(default_factory=list)
    source_pixel: Pixel | None = None
    ir_leak_pixel: Pixel | None = None

    @property
    def size(self) -> tuple[int, int]:
        """(width, height) of the image in pixels."""
        return int(self.canvas.image.shape[1]), int(self.canvas.image.shape[0])


def draw_path(canvas: MapCanvas, xy: np.ndarray, colour: Colour, thickness: int) -> np.ndarray:
    pixels = canvas.world_to_pixels(xy)
    if len(pixels) > 1:
        keep = np.concatenate([[True], np.any(np.diff(pixels, axis=0) != 0, axis=1)])
        pixels = pixels[keep]
    if len(pixels) > 1:
        cv2.polylines(canvas.image, [pixels.reshape(-1, 1, 2)], False, colour, thickness, LINE)
    elif len(pixels) == 1:
        cv2.circle(canvas.image, tuple(int(v) for v in pixels[0]), thickness, colour, -1)
    return pixels


def draw_detectors(canvas: MapCanvas, report: dict[str, Any]) -> dict[str, Pixel]:
    drawn: dict[str, Pixel] = {}
    for ident, point, level in detectors(report):
        px = canvas.world_to_pixel(*point)
        draw_symbol(canvas.image, "detector", px)
        draw_label(
            canvas.image, ident if level is None else f"{ident}: {level:.1f}", px, DETECTOR_COLOUR
        )
        drawn[ident] = px
    return drawn


def picture_title(report: dict[str, Any], what: str) -> str:
    world = as_dict(report.get("world")).get("world")
    mission = report.get("mission", "mission")
    where = f" in {world}" if isinstance(world, str) else ""
    return f"{what}: {mission}{where} ({report.get('status', '?')})"


def write_png(path: Path, image: np.ndarray) -> None:
    """Write atomically (a reader never sees half a picture)."""
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise OSError(f"{path}: PNG encoding failed")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".png.tmp")
    tmp.write_bytes(data.tobytes())
    tmp.replace(path)
