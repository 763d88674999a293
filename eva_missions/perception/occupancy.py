"""A log-odds occupancy grid built from LiDAR scans, with vectorised ray tracing.

Log-odds are **log10 odds** throughout: ``l = log10(p / (1 - p))``. The defaults are the
original pipeline's (system brief, "Obstacle detection"): P(occupied | hit) = 0.75
(+0.477), P(occupied | miss) = 0.45 (-0.087), clamp to [-2.0, 3.5] and "occupied" above
0.35. With these values a single hit marks a cell occupied -- one of the original's
known faults, kept here on purpose because the baseline detector reproduces it.

Ray tracing is done for every beam of a scan at once (:func:`trace_scan`): each beam is
a digital line from the sensor's cell to its end cell with ``max(|dx|, |dy|)`` steps,
the same cells a Bresenham line visits (up to how ties are rounded). Within one scan a
cell gets at most one update: the hit if any beam ends in it, otherwise the miss if any
beam passes through it. No Python loop runs per beam or per cell.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from eva_missions.gridmap import GridMap

Pose = Sequence[float]  # (x, y, yaw) of the sensor in map coordinates


def log10_odds(p: float) -> float:
    """``log10(p / (1 - p))``; ``p`` must lie strictly between 0 and 1."""
    if not 0.0 < p < 1.0:
        raise ValueError(f"probability must be in (0, 1), got {p}")
    return math.log10(p / (1.0 - p))


@dataclass(frozen=True)
class BeamTrace:
    """The cells every beam of one scan visits, as ``(beams, steps)`` arrays.

    Step ``t`` of beam ``b`` is the cell ``flat[b, t]`` (an index into ``grid.ravel()``)
    at ``along[b, t]`` metres from the sensor. ``inside`` marks steps that exist for
    that beam and lie on the grid; ``is_end`` marks each beam's end cell. ``hit`` says
    which beams had a return (their end cell is a hit); no-return beams that are traced
    end at ``range_max`` and only clear cells. ``end_x``/``end_y`` are the beam end
    points and ``ranges`` the traced length of each beam (metres).
    """

    flat: np.ndarray
    inside: np.ndarray
    is_end: np.ndarray
    along: np.ndarray
    hit: np.ndarray
    end_x: np.ndarray
    end_y: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray

    def hit_cells(self) -> np.ndarray:
        """Flat indices of end cells of beams with a return (may repeat)."""
        cells: np.ndarray = self.flat[self.is_end & self.inside & self.hit[:, None]]
        return cells

    def miss_cells(self, tolerance: float = 0.0) -> np.ndarray:
        """Flat indices of cells passed through (may repeat).

        That is every traced cell except the end cell of a beam with a return; with
        ``tolerance`` > 0, cells less than ``tolerance`` metres in front of a return are
        left out too, so that range noise does not clear the cells of the object hit.
        """
        keep = self.inside & ~(self.is_end & self.hit[:, None])
        if tolerance > 0.0:
            limit = np.where(self.hit, self.ranges - tolerance, np.inf)
            keep &= self.along < limit[:, None]
        cells: np.ndarray = self.flat[keep]
        return cells


def as_ranges(ranges: Sequence[float | None] | np.ndarray) -> np.ndarray:
    """A scan's ranges as a float64 array; ``None`` (JSON null, "no return") becomes inf."""
    if isinstance(ranges, np.ndarray):
        return ranges.astype(np.float64, copy=False).ravel()
    return np.array([math.inf if v is None else v for v in ranges], dtype=np.float64)


def beam_angles(yaw: float, n: int, angle_min: float, angle_increment: float) -> np.ndarray:
    """Map-frame bearing of each of ``n`` beams of a scan taken at heading ``yaw``."""
    return yaw + angle_min + angle_increment * np.arange(n)


def trace_scan(
    like: GridMap,
    pose: Pose,
    ranges: Sequence[float | None] | np.ndarray,
    angle_min: float,
    angle_increment: float,
    range_max: float,
    range_min: float = 0.0,
    trace_no_return: bool = True,
) -> BeamTrace:
    """Trace all beams of a scan on ``like``'s grid (see :class:`BeamTrace`).

    A range that is finite and in ``[range_min, range_max)`` is a return. ``inf`` or
    a range at or beyond ``range_max`` is "no return": traced to ``range_max`` as pure
    misses when ``trace_no_return``, else dropped. NaN, negative and below-``range_min``
    ranges are dropped (the LDS-01 reports 0 for "no measurement").
    """
    r = as_ranges(ranges)
    angles = beam_angles(float(pose[2]), r.size, angle_min, angle_increment)
    finite = np.isfinite(r)
    hit = finite & (r >= max(range_min, 1e-9)) & (r < range_max)
    no_return = np.isposinf(r) | (finite & (r >= range_max))
    if not trace_no_return:
        no_return[:] = False
    use = hit | no_return
    r, angles, hit = np.where(hit, r, range_max)[use], angles[use], hit[use]
    x0, y0 = float(pose[0]), float(pose[1])
    ex, ey = x0 + r * np.cos(angles), y0 + r * np.sin(angles)
    res, (ox, oy) = like.resolution, like.origin
    cx0, cy0 = math.floor((x0 - ox) / res), math.floor((y0 - oy) / res)
    cx1 = np.floor((ex - ox) / res).astype(np.int64)
    cy1 = np.floor((ey - oy) / res).astype(np.int64)
    dx, dy = cx1 - cx0, cy1 - cy0
    steps = np.maximum(np.abs(dx), np.abs(dy))
    t = np.arange(int(steps.max(initial=0)) + 1)[None, :]
    frac = t / np.maximum(steps, 1)[:, None]
    ix = cx0 + np.rint(frac * dx[:, None]).astype(np.int64)
    iy = cy0 + np.rint(frac * dy[:, None]).astype(np.int64)
    exists = t <= steps[:, None]
    inside = exists & (ix >= 0) & (iy >= 0) & (ix < like.width) & (iy < like.height)
    flat = np.where(inside, iy * like.width + ix, -1)
    return BeamTrace(
        flat=flat,
        inside=inside,
        is_end=t == steps[:, None],
        along=frac * r[:, None],
        hit=hit,
        end_x=ex,
        end_y=ey,
        ranges=r,
        angles=angles,
    )


def veiled_beams(ranges: np.ndarray, angle_increment: float, min_angle_deg: float) -> np.ndarray:
    """Bool per beam: an isolated *veiling* return (mixed pixel) between two surfaces.

    The test of ROS ``laser_filters``' ``ScanShadowsFilter``: the angle at a return
    between its beam and the line to a neighbour's point is
    ``atan2(r_j sin(d), r_i - r_j cos(d))``; below ``min_angle_deg`` (or above 180 minus
    it) the two points lie almost along the beam. A return for which that holds toward
    *both* neighbours floats between a nearer and a farther surface, which no surface
    seen by all three beams does but a footprint split over two surfaces (reporting a
    range between them) does. The outermost returns of an object in front of a far
    background hold it on one side only and are kept. ``min_angle_deg <= 0``: none.
    """
    r = np.asarray(ranges, dtype=np.float64)
    if min_angle_deg <= 0 or r.size < 3:
        return np.zeros(r.shape, dtype=bool)
    lo, d = math.radians(min_angle_deg), angle_increment
    veiled = np.isfinite(r)
    for shift in (1, -1):
        rj = np.roll(r, shift)
        with np.errstate(invalid="ignore"):
            angle = np.arctan2(rj * math.sin(d), r - rj * math.cos(d))
        veiled &= np.isfinite(rj) & ((angle < lo) | (angle > math.pi - lo))
    return veiled


class UniqueCells:
    """Deduplicates flat cell indices in O(n) with a grid-sized scratch array.

    ``scratch[idx] = arange(n)`` leaves, in every touched cell, the position of the last
    occurrence; exactly one occurrence of each cell reads its own position back. Stale
    values in untouched cells are never read, so the scratch needs no reset.
    """

    def __init__(self, size: int) -> None:
        self._scratch = np.zeros(size, dtype=np.int64)
        self._flag = np.zeros(size, dtype=bool)

    def unique(self, idx: np.ndarray) -> np.ndarray:
        pos = np.arange(idx.size)
        self._scratch[idx] = pos
        unique: np.ndarray = idx[self._scratch[idx] == pos]
        return unique

    def without(self, idx: np.ndarray, remove: np.ndarray) -> np.ndarray:
        """``idx`` minus the cells in ``remove`` (both flat indices)."""
        self._flag[remove] = True
        kept: np.ndarray = idx[~self._flag[idx]]
        self._flag[remove] = False
        return kept


class LogOddsGrid:
    """Occupancy grid in log10 odds with the geometry (size, resolution, origin) of ``like``.

    ``log_odds[iy, ix]`` starts at 0 (p = 0.5, unknown). ``hits`` and ``misses`` count,
    per cell, the scans in which it was hit / passed through. ``clamp`` bounds the log
    odds (log10) so that the grid can change its mind; ``occupied_threshold`` is in log10
    odds too.
    """

    def __init__(
        self,
        like: GridMap,
        p_hit: float = 0.75,
        p_miss: float = 0.45,
        clamp: tuple[float, float] = (-2.0, 3.5),
        occupied_threshold: float = 0.35,
        trace_no_return: bool = True,
        range_min: float = 0.0,
    ) -> None:
        self.like = like
        self.l_hit = log10_odds(p_hit)
        self.l_miss = log10_odds(p_miss)
        if not clamp[0] < 0.0 < clamp[1]:
            raise ValueError(f"clamp must satisfy low < 0 < high, got {clamp}")
        self.clamp = (float(clamp[0]), float(clamp[1]))
        self.occupied_threshold = float(occupied_threshold)
        self.trace_no_return = trace_no_return
        self.range_min = float(range_min)
        shape = (like.height, like.width)
        self.log_odds = np.zeros(shape, dtype=np.float64)
        self.hits = np.zeros(shape, dtype=np.int32)
        self.misses = np.zeros(shape, dtype=np.int32)
        self.scans = 0
        self._unique = UniqueCells(like.width * like.height)

    def integrate(
        self,
        pose: Pose,
        ranges: Sequence[float | None] | np.ndarray,
        angle_min: float,
        angle_increment: float,
        range_max: float,
    ) -> None:
        """Ray-trace one scan taken at ``pose`` (the sensor's pose in map coordinates).

        End cells of returns get the hit update, cells before them the miss update;
        ``inf`` (no return) clears cells up to ``range_max`` when ``trace_no_return``
        (the default), else is ignored.
        """
        trace = trace_scan(
            self.like,
            pose,
            ranges,
            angle_min,
            angle_increment,
            range_max,
            range_min=self.range_min,
            trace_no_return=self.trace_no_return,
        )
        self.integrate_trace(trace)

    def integrate_trace(self, trace: BeamTrace) -> None:
        """Apply an already traced scan (lets a caller trace once and use it twice)."""
        hits = self._unique.unique(trace.hit_cells())
        misses = self._unique.without(self._unique.unique(trace.miss_cells()), hits)
        lo, lo_hi = self.log_odds.reshape(-1), self.clamp
        lo[hits] = np.minimum(lo[hits] + self.l_hit, lo_hi[1])
        lo[misses] = np.maximum(lo[misses] + self.l_miss, lo_hi[0])
        self.hits.reshape(-1)[hits] += 1
        self.misses.reshape(-1)[misses] += 1
        self.scans += 1

    def occupied(self) -> np.ndarray:
        """Bool ``(height, width)``: log10 odds above ``occupied_threshold``."""
        return self.log_odds > self.occupied_threshold

    def probability(self) -> np.ndarray:
        """P(occupied) per cell."""
        return 1.0 / (1.0 + np.power(10.0, -self.log_odds))

    def observed(self) -> np.ndarray:
        """Bool: cells any beam has ended in or passed through."""
        return (self.hits + self.misses) > 0

    def reset(self) -> None:
        self.log_odds[:] = 0.0
        self.hits[:] = 0
        self.misses[:] = 0
        self.scans = 0
