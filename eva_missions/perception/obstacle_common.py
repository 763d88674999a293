"""What both obstacle detectors share: the obstacle record, grid morphology, tracking.

:class:`DetectedObstacle` is what a detector's ``detect`` returns (map coordinates,
metres); :class:`Tracker` gives obstacles stable ids across ``detect`` calls. The
morphology helpers work on uint8 / bool masks of a :class:`~eva_missions.gridmap.GridMap`'s
cells (row = y index, column = x index).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from eva_missions.gridmap import GridMap

Point = tuple[float, float]


@dataclass
class DetectedObstacle:
    """One obstacle in map coordinates (metres).

    ``size`` is the largest extent, ``width <= length`` the two extents, ``outline`` a
    polygon, ``scans`` how many scans saw it, ``confidence`` in [0, 1], ``shape`` one of
    ``"circle"``, ``"rectangle"``, ``"blob"`` (what was fitted).
    """

    id: int
    x: float
    y: float
    size: float
    width: float
    length: float
    outline: list[Point]
    scans: int
    confidence: float
    shape: str

    def to_record(self) -> dict[str, Any]:
        """JSON-friendly ``{id, x, y, size, outline, scans, confidence, shape}``."""
        return {
            "id": int(self.id),
            "x": round(float(self.x), 4),
            "y": round(float(self.y), 4),
            "size": round(float(self.size), 4),
            "outline": [[round(float(a), 4), round(float(b), 4)] for a, b in self.outline],
            "scans": int(self.scans),
            "confidence": round(float(self.confidence), 3),
            "shape": self.shape,
        }


def disc_kernel(radius_cells: int) -> np.ndarray:
    """uint8 disc structuring element: cells within ``radius_cells`` of the centre."""
    r = int(radius_cells)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    kernel: np.ndarray = ((xx**2 + yy**2) <= r * r).astype(np.uint8)
    return kernel


def known_area_mask(static: GridMap) -> npt.NDArray[np.bool_]:
    """Bool mask of the map's known area, derived from the map itself.

    The largest 8-connected region of known (not UNKNOWN) cells with its holes filled:
    stray known pixels outside the room are dropped and unknown pockets inside it (the
    unseen inside of furniture) are kept in.
    """
    known = static.known.astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(known, connectivity=8)
    if n <= 1:
        return np.zeros(static.grid.shape, dtype=bool)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    from scipy.ndimage import binary_fill_holes  # lazy: a slow import

    return np.asarray(binary_fill_holes(labels == largest), dtype=bool)


def square_morphology(
    mask: np.ndarray, op: int, size: int, opencv_shift: bool = False
) -> np.ndarray:
    """Closing (``cv2.MORPH_CLOSE``) or opening of a uint8 mask with a ``size``-square.

    ``cv2.morphologyEx`` uses the same anchor for both of its passes, so an even kernel
    moves the result by one cell toward +x, +y. Here the second pass uses the mirrored
    anchor, which keeps the result in place (``opencv_shift`` gives OpenCV's result).
    ``size`` <= 1 returns the mask unchanged.
    """
    if size <= 1:
        return mask
    kernel = np.ones((size, size), np.uint8)
    if opencv_shift:
        return cv2.morphologyEx(mask, op, kernel)
    first, second = (cv2.dilate, cv2.erode) if op == cv2.MORPH_CLOSE else (cv2.erode, cv2.dilate)
    a = size // 2
    mirrored = (size - 1 - a, size - 1 - a)
    return second(first(mask, kernel, anchor=(a, a)), kernel, anchor=mirrored)


def contour_centroid(contour: np.ndarray) -> tuple[float, float]:
    """Centroid ``(col, row)`` of a contour from its moments.

    A contour of one pixel or a straight line has zero area (``m00 == 0``), which crashed
    the original; the mean of its points is used then.
    """
    m = cv2.moments(contour)
    if abs(m["m00"]) > 1e-9:
        return m["m10"] / m["m00"], m["m01"] / m["m00"]
    pts = contour.reshape(-1, 2).astype(np.float64)
    return float(pts[:, 0].mean()), float(pts[:, 1].mean())


def cells_to_world(like: GridMap, cols: np.ndarray, rows: np.ndarray) -> list[Point]:
    """Map points (metres) of the centres of cells ``(cols[k], rows[k])``."""
    xs, ys = like.cell_to_world(cols, rows)
    return [(float(a), float(b)) for a, b in zip(np.atleast_1d(xs), np.atleast_1d(ys), strict=True)]


class Tracker:
    """Stable ids for obstacles across ``detect`` calls (nearest-neighbour assignment).

    A new detection takes the id of the nearest remaining track within ``gate`` metres
    (plus half the larger of the two sizes); the assignment is globally optimal
    (Hungarian). With ``keep_lost`` tracks that are not detected again are kept.
    """

    def __init__(self, gate: float, keep_lost: bool) -> None:
        self.gate = gate
        self.keep_lost = keep_lost
        self.tracks: dict[int, DetectedObstacle] = {}
        self.next_id = 1

    def update(self, found: list[DetectedObstacle]) -> list[DetectedObstacle]:
        """Give each of ``found`` its id (in place); return the tracks, by id."""
        ids = list(self.tracks)
        matched: dict[int, int] = {}
        if ids and found:
            old = np.array([[self.tracks[i].x, self.tracks[i].y] for i in ids])
            new = np.array([[o.x, o.y] for o in found])
            cost = np.hypot(old[:, None, 0] - new[None, :, 0], old[:, None, 1] - new[None, :, 1])
            sizes = np.maximum.outer([self.tracks[i].size for i in ids], [o.size for o in found])
            gate = self.gate + 0.5 * sizes
            from scipy.optimize import linear_sum_assignment  # lazy: a slow import

            rows, cols = linear_sum_assignment(np.where(cost <= gate, cost, 1e6))
            pairs = zip(rows, cols, strict=True)
            matched = {int(c): ids[r] for r, c in pairs if cost[r, c] <= gate[r, c]}
        current: dict[int, DetectedObstacle] = {}
        for j, obstacle in enumerate(found):
            if j in matched:
                obstacle.id = matched[j]
            else:
                obstacle.id = self.next_id
                self.next_id += 1
            current[obstacle.id] = obstacle
        if self.keep_lost:
            self.tracks.update(current)
        else:
            self.tracks = current
        return [self.tracks[i] for i in sorted(self.tracks)]

    def drop(self, track_id: int) -> None:
        """Forget a track (it went away); its id is not given out again."""
        self.tracks.pop(track_id, None)


def pose_certain(pose_std: float, angular_speed: float, max_std: float, max_w: float) -> bool:
    """Whether a scan may be integrated: pose std and turn rate within the limits."""
    return bool(pose_std <= max_std and abs(angular_speed) <= max_w)
