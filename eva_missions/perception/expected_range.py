"""The expected-range obstacle detector: beams shorter than the original map predicts.

The better method (the baseline is :mod:`eva_missions.perception.obstacle_baseline`):

1. Scans are integrated only while the pose is certain (``pose_std`` and
   ``angular_speed`` small), and each scan's pose is first aligned to the original map
   (:func:`~eva_missions.perception.scan_matching.align_scan`), which removes most of a
   few-cm pose error. A scan whose beams pass through many mapped walls at that pose (a
   wrong alignment, or a pose too far off) is tried at the unaligned estimate and dropped
   if that fails too.
2. Each beam is compared with the range expected from the original map at that pose. A
   return much shorter than expected (``margin_abs + margin_rel * expected``) whose end
   point lies more than ``wall_clearance`` from every mapped wall is *new evidence*.
   Objects near walls survive (0.1 m instead of the baseline's 0.3 m dilation).
3. Evidence accumulates per cell over scans: the number of scans in which a cell got new
   evidence against the number in which a beam passed through it. A cell is an obstacle
   cell once it has ``min_hits`` scans of evidence and a hit ratio >= ``min_hit_ratio``.
4. Obstacle cells are grouped into connected components; two components are merged when
   the space between them was never seen by a beam (the faces of one box seen from two
   sides), and kept apart when beams went through the gap (two objects 0.2 m apart).
5. Each group's evidence points are fitted with a circle or a rectangle
   (:func:`eva_missions.perception.outline.fit_shape`), which puts the centre behind the
   seen face rather than on it.
6. Obstacles are tracked with stable ids (nearest-neighbour assignment). A confirmed
   obstacle is kept when it is out of view; it is dropped only when beams now pass
   through the cells it was made of (it went away).

The detector also counts, per cell of the original map, the scans whose beams went
through it: :func:`eva_missions.perception.obstacles.removed_objects` reads them.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np

from eva_missions.gridmap import GridMap
from eva_missions.perception.obstacle_common import DetectedObstacle, Tracker, pose_certain
from eva_missions.perception.occupancy import (
    BeamTrace,
    LogOddsGrid,
    Pose,
    UniqueCells,
    as_ranges,
    beam_angles,
    trace_scan,
    veiled_beams,
)
from eva_missions.perception.outline import ShapeParams, circle_shape, fit_shape, split_circle
from eva_missions.perception.scan_matching import MapField, align_scan


class _Part(NamedTuple):
    """One obstacle of a detection, with the cells and points it was fitted to."""

    obstacle: DetectedObstacle
    cells: np.ndarray
    points: np.ndarray
    cluster: int


def overlap_share(a: DetectedObstacle, b: DetectedObstacle) -> float:
    """Area common to the convex hulls of two outlines, over the smaller hull's area."""
    hulls = [cv2.convexHull(np.asarray(o.outline, dtype=np.float32)) for o in (a, b)]
    smaller = min(cv2.contourArea(h) for h in hulls)
    if smaller <= 0.0:
        return 0.0
    common, _ = cv2.intersectConvexConvex(hulls[0], hulls[1])
    return float(common) / smaller


@dataclass
class ExpectedRangeParams:
    """Settings of :class:`ExpectedRangeDetector` (metres, radians, counts of scans)."""

    # the new log-odds grid (kept for outlines; the original's values)
    p_hit: float = 0.75
    p_miss: float = 0.45
    clamp: tuple[float, float] = (-2.0, 3.5)
    occupied_threshold: float = 0.35
    # integrate a scan only while the pose is certain (circling at 0.21 rad/s is allowed)
    max_pose_std: float = 0.10
    max_angular_speed: float = 0.4
    range_min: float = 0.12
    # A beam with no return says nothing of the space it crossed: dark, shiny or grazed
    # surfaces give none (the LDS-01 reports 0), so it is not traced as free.
    trace_no_return: bool = False
    # Returns at range edges whose neighbours lie almost along the beam are mixed pixels
    # (ROS laser_filters' ScanShadowsFilter test, this many degrees); 0 keeps them.
    veil_min_angle_deg: float = 10.0
    # A LiDAR unit's range scale error (the LDS-01's accuracy is +-5 %) is estimated
    # against the map: the median ratio of measured to expected range of wall returns
    # (sampled every ``calibration_stride`` beams, within ``calibration_band`` of 1),
    # applied once ``calibration_min_samples`` are in.
    calibrate_range: bool = True
    calibration_stride: int = 6
    calibration_band: float = 0.12
    calibration_min_range: float = 0.5
    calibration_min_samples: int = 300
    calibration_keep: int = 20_000
    # scan-to-map alignment of the estimated pose
    align_to_map: bool = True
    align_iterations: int = 8
    align_inlier: float = 0.10  # ends farther than this from a mapped wall do not pull
    align_huber: float = 0.02
    align_prior_xy: float = 0.10  # std of the weak prior on the estimated pose
    align_prior_yaw: float = 0.05
    align_max_shift: float = 0.20  # larger corrections are not trusted
    align_max_turn: float = 0.10
    align_min_beams: int = 30
    # a scan whose beams go through mapped walls this often (share of returns) has a
    # wrong pose: it is tried at the unaligned estimate, then dropped
    max_see_through: float = 0.15
    wall_offset_cells: float = 0.0  # where a wall surface lies in its cell (see MapField)
    # beam test
    margin_abs: float = 0.15
    margin_rel: float = 0.05  # x the expected range
    wall_clearance: float = 0.10
    cast_step_cells: float = 0.5
    pass_tolerance: float = 0.08  # cells this close in front of a return are not "passed"
    # evidence and objects
    min_hits: int = 3
    min_hit_ratio: float = 0.3
    min_scans: int = 4
    min_points: int = 8
    merge_gap: float = 0.45
    merge_max_seen_fraction: float = 0.25
    merge_seen_passes: int = 2
    drop_hit_ratio: float = 0.1
    # A kept obstacle whose cells beams passed through this many times since it was last
    # detected, with hits below ``min_hit_ratio`` of those scans, was never there.
    drop_min_passes: int = 20
    merge_overlap: float = 0.25  # outlines overlapping by this share of the smaller: one
    split_touching: bool = True  # a cylinder touching another object is two obstacles
    track_gate: float = 0.3
    max_points: int = 400_000
    shape: ShapeParams = field(default_factory=ShapeParams)


class ExpectedRangeDetector:
    """Obstacles from beams shorter than the original map predicts (see the module doc).

    State kept per cell (``(height, width)`` int32): ``new_hits`` (scans with new
    evidence ending in the cell), ``passes`` (scans with a beam through it, beyond
    ``pass_tolerance`` of its return), ``hits_all`` (scans with any return in it) and
    ``removal_passes`` (scans with a beam that went clearly farther than the map allows
    and passed through this cell as the first solid cell of the map on its way).
    ``grid`` is a log-odds grid of the same scans (aligned poses), for outlines.
    """

    def __init__(self, static: GridMap, params: ExpectedRangeParams | None = None) -> None:
        self.static = static
        self.params = params or ExpectedRangeParams()
        p = self.params
        self.grid = LogOddsGrid(
            static, p.p_hit, p.p_miss, p.clamp, p.occupied_threshold, range_min=p.range_min
        )
        # Unknown cells count as solid: the SLAM map has gaps in walls next to unknown space.
        self.solid = ~static.free
        self.field = MapField(static, self.solid, p.wall_offset_cells)
        shape = static.grid.shape
        self.new_hits = np.zeros(shape, np.int32)
        self.passes = np.zeros(shape, np.int32)
        self.hits_all = np.zeros(shape, np.int32)
        self.removal_passes = np.zeros(shape, np.int32)
        self.scans_skipped = 0  # pose uncertain or turning
        self.scans_rejected = 0  # contradicted the map at every pose tried
        self.scans_aligned = 0  # integrated at the map-aligned pose
        self.last_pose: tuple[float, float, float] | None = None
        self._unique = UniqueCells(static.width * static.height)
        self._points: list[np.ndarray] = []
        self._n_points = 0
        self._tracker = Tracker(p.track_gate, keep_lost=True)
        self._track_cells: dict[int, np.ndarray] = {}
        self._track_counts: dict[int, tuple[float, float]] = {}  # _counts when last found
        self._ratios = np.zeros(p.calibration_keep)
        self._n_ratios = 0
        self.range_scale = 1.0  # measured / true range of this LiDAR, estimated

    @property
    def scans_integrated(self) -> int:
        """Scans integrated so far (skipped and rejected ones are not)."""
        return self.grid.scans

    # -- per scan ------------------------------------------------------------------------

    def integrate(
        self,
        pose: Pose,
        ranges: Sequence[float | None] | np.ndarray,
        angle_min: float,
        angle_increment: float,
        range_max: float,
        pose_std: float = 0.0,
        angular_speed: float = 0.0,
    ) -> None:
        """Add one scan taken at the estimated ``pose``; ignored while the pose is unsure."""
        p = self.params
        if not pose_certain(pose_std, angular_speed, p.max_pose_std, p.max_angular_speed):
            self.scans_skipped += 1
            return
        raw = as_ranges(ranges)
        r = raw / self.range_scale if self.range_scale != 1.0 else raw
        if p.veil_min_angle_deg > 0:
            r = np.where(veiled_beams(r, angle_increment, p.veil_min_angle_deg), np.nan, r)
        chosen = self._consistent_trace(pose, r, angle_min, angle_increment, range_max)
        if chosen is None:
            self.scans_rejected += 1
            return
        used, trace, through, keep = chosen
        self.last_pose = used
        if p.calibrate_range:
            self._calibrate(used, raw, angle_min, angle_increment, range_max)
        self.grid.integrate_trace(trace)
        self._count(trace, self._new_evidence(trace, used, range_max), used)
        # Only the first mapped cell a beam went through: the one it should have hit. Cells
        # behind a wall's surface are never hit, so a few scans at a bad pose would
        # otherwise make them look removed.
        rows = np.flatnonzero(through)
        first = trace.flat[rows, np.argmax(keep[rows], axis=1)]
        self.removal_passes.reshape(-1)[self._unique.unique(first)] += 1

    def _consistent_trace(
        self,
        pose: Pose,
        r: np.ndarray,
        angle_min: float,
        angle_increment: float,
        range_max: float,
    ) -> tuple[tuple[float, float, float], BeamTrace, np.ndarray, np.ndarray] | None:
        """The scan traced at the map-aligned pose, else at the estimate, whichever first
        puts at most ``max_see_through`` of its returns through mapped walls; None if
        neither does. Returns (pose used, trace, see-through beams, their solid steps)."""
        p = self.params
        candidates = [(float(pose[0]), float(pose[1]), float(pose[2]))]
        if p.align_to_map:
            rel = beam_angles(0.0, r.size, angle_min, angle_increment)
            hit = np.isfinite(r) & (r < range_max)
            aligned, accepted = align_scan(self.field, pose, np.where(hit, r, np.nan), rel, p)
            if accepted:
                candidates.insert(0, aligned)
        for k, candidate in enumerate(candidates):
            trace = trace_scan(
                self.static,
                candidate,
                r,
                angle_min,
                angle_increment,
                range_max,
                range_min=p.range_min,
                trace_no_return=p.trace_no_return,
            )
            through, keep = self._see_through(trace, candidate, range_max)
            if through.sum() <= p.max_see_through * max(int(trace.hit.sum()), 1):
                self.scans_aligned += int(len(candidates) == 2 and k == 0)
                return candidate, trace, through, keep
        return None

    def _calibrate(
        self,
        pose: Pose,
        raw: np.ndarray,
        angle_min: float,
        angle_increment: float,
        range_max: float,
    ) -> None:
        """Add this scan's measured / expected range ratios of wall returns; update
        ``range_scale`` to their median once there are enough."""
        p = self.params
        idx = np.arange(0, raw.size, p.calibration_stride)
        r = raw[idx]
        ok = np.isfinite(r) & (r >= p.calibration_min_range) & (r < range_max)
        if not ok.any():
            return
        idx, r = idx[ok], r[ok]
        angles = beam_angles(float(pose[2]), raw.size, angle_min, angle_increment)[idx]
        expected = self.expected_ranges(pose, angles, range_max)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = r / expected
        ratio = ratio[np.isfinite(ratio) & (np.abs(ratio - 1.0) <= p.calibration_band)]
        if not ratio.size:
            return
        slots = (self._n_ratios + np.arange(ratio.size)) % p.calibration_keep
        self._ratios[slots] = ratio
        self._n_ratios += ratio.size
        if self._n_ratios >= p.calibration_min_samples:
            self.range_scale = float(
                np.median(self._ratios[: min(self._n_ratios, p.calibration_keep)])
            )

    def expected_ranges(self, pose: Pose, angles: np.ndarray, range_max: float) -> np.ndarray:
        """Range at which each beam (map-frame ``angles``) would meet the original map.

        Sampled every ``cast_step_cells`` cells; ``inf`` when no solid cell lies within
        ``range_max``. Off the map counts as solid.
        """
        like = self.static
        res = like.resolution
        step = self.params.cast_step_cells  # in cells
        s = step * np.arange(1, int(math.ceil(range_max / (step * res))) + 2)
        gx = (float(pose[0]) - like.origin[0]) / res + np.cos(angles)[:, None] * s
        gy = (float(pose[1]) - like.origin[1]) / res + np.sin(angles)[:, None] * s
        ix, iy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
        inb = (ix >= 0) & (iy >= 0) & (ix < like.width) & (iy < like.height)
        solid = np.ones(gx.shape, dtype=bool)
        solid[inb] = self.solid[iy[inb], ix[inb]]
        first = np.argmax(solid, axis=1)
        found = solid[np.arange(len(first)), first]
        return np.where(found, (s[first] - step / 2.0) * res, np.inf)

    def _new_evidence(self, trace: BeamTrace, pose: Pose, range_max: float) -> np.ndarray:
        """Bool per traced beam: a return much shorter than expected, away from walls.

        The wall-clearance test goes first: most returns are walls, and only the few
        that end in open space need the expected range cast on the map.
        """
        p = self.params
        new = trace.hit & (self.field.nearest(trace.end_x, trace.end_y) > p.wall_clearance)
        if new.any():
            expected = self.expected_ranges(pose, trace.angles[new], range_max)
            finite = np.where(np.isinf(expected), 0.0, expected)
            limit = expected - (p.margin_abs + p.margin_rel * finite)
            new[new] = trace.ranges[new] < limit
        return new

    def _see_through(
        self, trace: BeamTrace, pose: Pose, range_max: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Beams that went through cells the original map has solid, and those cells.

        Returns (bool per beam, bool per traced step). A beam counts only when it went
        clearly farther than the map allows (``margin_abs`` + ``margin_rel`` x the
        expected range), so a digital line grazing a wall does not. Many such beams mean
        a wrong pose (or a large removed object); a few, what was removed from the map.
        """
        p = self.params
        keep = self.solid.reshape(-1)[np.maximum(trace.flat, 0)] & trace.inside
        keep &= trace.along < np.where(trace.hit, trace.ranges - p.pass_tolerance, np.inf)[:, None]
        beams = keep.any(axis=1)
        if beams.any():
            expected = self.expected_ranges(pose, trace.angles[beams], range_max)
            far = trace.ranges[beams] > expected + p.margin_abs + p.margin_rel * expected
            beams[beams] = far
        return beams, keep

    def _count(self, trace: BeamTrace, new: np.ndarray, pose: Pose) -> None:
        """Per-scan counts (each cell at most once a scan) and the new evidence points."""
        uniq = self._unique
        end_flat = trace.flat[trace.is_end]
        end_inside = trace.inside[trace.is_end]
        new &= end_inside
        hits = uniq.unique(trace.hit_cells())
        passes = uniq.without(uniq.unique(trace.miss_cells(self.params.pass_tolerance)), hits)
        self.new_hits.reshape(-1)[uniq.unique(end_flat[new])] += 1
        self.hits_all.reshape(-1)[hits] += 1
        self.passes.reshape(-1)[passes] += 1
        if new.any():
            n = int(new.sum())
            chunk = np.column_stack(
                [
                    trace.end_x[new],
                    trace.end_y[new],
                    np.full(n, float(pose[0])),
                    np.full(n, float(pose[1])),
                    np.full(n, float(self.grid.scans)),
                ]
            )
            self._points.append(chunk)
            self._n_points += n
            while self._n_points > self.params.max_points and len(self._points) > 1:
                self._n_points -= len(self._points.pop(0))

    # -- objects -------------------------------------------------------------------------

    def evidence_mask(self) -> np.ndarray:
        """Bool: cells with enough scans of new evidence and a high enough hit ratio."""
        p = self.params
        nh = self.new_hits
        ratio = nh / np.maximum(nh + self.passes, 1)
        mask: np.ndarray = (nh >= p.min_hits) & (ratio >= p.min_hit_ratio)
        return mask

    def detect(self) -> list[DetectedObstacle]:
        """Confirmed obstacles so far, with stable ids (kept when out of view)."""
        labels = self._clusters()
        pts = np.concatenate(self._points) if self._points else np.zeros((0, 5))
        ix, iy = self.static.world_to_cell(pts[:, 0], pts[:, 1])
        inb = self.static.in_bounds(ix, iy)
        # Points within one cell of a cluster belong to it (its edge cells may not pass).
        grown = cv2.dilate(labels.astype(np.float32), np.ones((3, 3), np.uint8))
        plab = np.zeros(len(pts), np.int64)
        plab[inb] = grown[iy[inb], ix[inb]].astype(np.int64)
        flat = labels.ravel()
        parts: list[_Part] = []
        for k in np.unique(flat[flat > 0]):
            cells = np.flatnonzero(flat == k)
            group = pts[plab == k]
            parts += [_Part(o, cells, group, int(k)) for o in self._obstacles(group, cells)]
        parts = self._merge_overlapping(parts)
        found = [part.obstacle for part in parts]
        reported = np.zeros(int(flat.max(initial=0)) + 1, dtype=bool)
        reported[[part.cluster for part in parts]] = True
        current = self._tracker.update(found)
        for part in parts:
            self._track_cells[part.obstacle.id] = part.cells
            self._track_counts[part.obstacle.id] = self._counts(part.cells)
        seen_now = {o.id for o in found}
        for obstacle in current:
            if obstacle.id not in seen_now and self._stale(obstacle, reported[flat], found):
                self._tracker.drop(obstacle.id)
                self._track_cells.pop(obstacle.id, None)
                self._track_counts.pop(obstacle.id, None)
        return [o for o in current if o.id in self._tracker.tracks]

    def _counts(self, cells: np.ndarray) -> tuple[float, float]:
        """Scans of new evidence and of beams passing, summed over ``cells``."""
        nh = float(self.new_hits.reshape(-1)[cells].sum())
        return nh, float(self.passes.reshape(-1)[cells].sum())

    def _merge_overlapping(self, parts: list[_Part]) -> list[_Part]:
        """Obstacles of different clusters whose outlines overlap are one object (two
        solid objects do not interpenetrate; the faces of one box seen from two sides
        can make two clusters when pose error put beams into its inside): refit as one."""
        share = self.params.merge_overlap
        todo = collections.deque(parts)
        done: list[_Part] = []
        while todo:  # each merge checks only the merged part against the rest again
            part = todo.popleft()
            for i, other in enumerate(done):
                same = part.cluster == other.cluster
                if same or overlap_share(part.obstacle, other.obstacle) < share:
                    continue
                cells = np.union1d(other.cells, part.cells)
                group = np.concatenate([other.points, part.points])
                one = self._obstacle(group, cells)
                if one is None:
                    continue
                del done[i]
                todo.append(_Part(one, cells, group, min(part.cluster, other.cluster)))
                break
            else:
                done.append(part)
        return done

    def _stale(
        self, obstacle: DetectedObstacle, reported_cells: np.ndarray, found: list[DetectedObstacle]
    ) -> bool:
        """A kept obstacle not detected now: gone (beams pass where it was), never there
        (since it was last detected, beams went through its cells far more often than
        they ended there: a few scans' evidence at a bad pose), or absorbed (its cells
        belong to an obstacle detected now, e.g. after two pieces merged, or its outline
        overlaps one's)."""
        p = self.params
        cells = self._track_cells.get(obstacle.id)
        if cells is None or cells.size == 0:
            return False
        if np.any(reported_cells[cells]):
            return True
        if any(overlap_share(obstacle, other) >= p.merge_overlap for other in found):
            return True
        nh, npass = self._counts(cells)
        if nh / max(nh + npass, 1.0) < p.drop_hit_ratio:
            return True
        nh0, npass0 = self._track_counts.get(obstacle.id, (nh, npass))
        hits, passes = nh - nh0, npass - npass0
        return passes >= p.drop_min_passes and hits < p.min_hit_ratio * (hits + passes)

    def _obstacles(self, pts: np.ndarray, cells: np.ndarray) -> list[DetectedObstacle]:
        """The obstacles of one group: one, or a cylinder and what touches it (two
        objects closer than the LiDAR can see between, see :func:`split_circle`)."""
        p = self.params
        if p.split_touching and len(pts) >= 2 * p.min_points:
            mask = split_circle(pts[:, :2], pts[:, 2:4], p.shape)
            if mask is not None:
                circle = self._obstacle(pts[mask], cells, circle=True)
                other = self._obstacle(pts[~mask], cells)
                if circle is not None and other is not None:
                    return [circle, other]
        single = self._obstacle(pts, cells)
        return [single] if single is not None else []

    def _obstacle(
        self, pts: np.ndarray, cells: np.ndarray, circle: bool = False
    ) -> DetectedObstacle | None:
        """The obstacle fitted to one group's points (a circle when ``circle``)."""
        p = self.params
        scans = int(np.unique(pts[:, 4]).size) if len(pts) else 0
        if len(pts) < p.min_points or scans < p.min_scans:
            return None
        fit = circle_shape(pts[:, :2]) if circle else fit_shape(pts[:, :2], pts[:, 2:4], p.shape)
        if fit is None:
            return None
        nh = float(self.new_hits.reshape(-1)[cells].sum())
        npass = float(self.passes.reshape(-1)[cells].sum())
        support = 1.0 - 0.5 ** (scans / p.min_scans)
        confidence = support * min(1.0, 2.0 * nh / max(nh + npass, 1.0))
        return DetectedObstacle(
            id=0,
            x=fit.x,
            y=fit.y,
            size=fit.length,
            width=fit.width,
            length=fit.length,
            outline=fit.outline,
            scans=scans,
            confidence=confidence,
            shape=fit.shape,
        )

    def _clusters(self) -> np.ndarray:
        """int32 labels of obstacle cells: components, merged across unseen gaps."""
        # No closing: it would bridge the two-cell gap that 0.2 m between two objects
        # leaves once their faces' cells are counted; the seen/unseen test joins pieces.
        ev = self.evidence_mask().astype(np.uint8)
        n, labels = cv2.connectedComponents(ev, connectivity=8)
        if n > 2:
            labels = self._merge_unseen(labels, n)
        return labels

    def _merge_unseen(self, labels: np.ndarray, n: int) -> np.ndarray:
        """Relabel: components within ``merge_gap`` whose gap no beam saw through join."""
        gap = self.params.merge_gap / self.static.resolution
        rows, cols = np.nonzero(labels)
        lab = labels[rows, cols]
        order = np.argsort(lab, kind="stable")
        bounds = np.searchsorted(lab[order], np.arange(1, n + 1))
        comps = np.split(np.column_stack([cols, rows])[order], bounds[1 : n - 1])
        parent = list(range(n))

        def find(k: int) -> int:
            while parent[k] != k:
                parent[k] = parent[parent[k]]
                k = parent[k]
            return k

        for i in range(1, n):
            for j in range(i + 1, n):
                a, b = comps[i - 1], comps[j - 1]
                if np.any(a.min(0) - b.max(0) > gap) or np.any(b.min(0) - a.max(0) > gap):
                    continue
                d = np.hypot(a[:, None, 0] - b[None, :, 0], a[:, None, 1] - b[None, :, 1]).min()
                if d <= gap and self._gap_unseen(a, b, labels, i, j):
                    parent[find(j)] = find(i)
        lut = np.array([find(k) for k in range(n)], dtype=np.int32)
        merged: np.ndarray = lut[labels]
        return merged

    def _gap_unseen(self, a: np.ndarray, b: np.ndarray, labels: np.ndarray, i: int, j: int) -> bool:
        """True when beams never saw through the space between components ``i`` and ``j``."""
        p = self.params
        pts = np.vstack([a, b]).astype(np.int32)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        hull = np.zeros((hi[1] - lo[1] + 1, hi[0] - lo[0] + 1), np.uint8)
        cv2.fillConvexPoly(hull, cv2.convexHull(pts - lo), 1)
        window = (slice(lo[1], hi[1] + 1), slice(lo[0], hi[0] + 1))
        sub = labels[window]
        between = (hull > 0) & (sub != i) & (sub != j)
        if not between.any():
            return True
        passes, hits = self.passes[window][between], self.new_hits[window][between]
        seen_free = (passes >= p.merge_seen_passes) & (4 * hits <= passes)
        return bool(seen_free.mean() <= p.merge_max_seen_fraction)

    def removal_counts(self) -> tuple[np.ndarray, np.ndarray]:
        """Per-cell (scans passed through, scans hit), for :func:`removed_objects`."""
        return self.removal_passes, self.hits_all

    def reset(self) -> None:
        """Forget every scan (the range calibration is a property of the LiDAR: kept)."""
        for a in (self.new_hits, self.passes, self.hits_all, self.removal_passes):
            a[:] = 0
        self.grid.reset()
        self._points, self._n_points = [], 0
        self._tracker = Tracker(self.params.track_gate, keep_lost=True)
        self._track_cells = {}
        self._track_counts = {}
