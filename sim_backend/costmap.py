"""Layered 2D costmap: static map + LiDAR obstacle layer, inflated with a cost gradient.

Layers
    * **static**: every map cell that is not FREE (OCCUPIED *and* UNKNOWN) is an obstacle,
      and so is everything off the map. It never changes.
    * **dynamic**: cells marked by LiDAR returns and cleared by ray tracing. Clearing only
      ever touches this layer, so it cannot erase a static wall.

Inflation
    ``distance[iy, ix]`` is the distance (m) from the cell centre to the nearest obstacle
    cell's boundary, taken as centre-to-centre Euclidean distance minus half a cell (exact
    along the axes, up to ``0.2 * resolution`` too large on diagonals). ``cost`` follows
    Nav2's conventions: 255 unknown, 254 lethal (an obstacle, or a centre closer than the
    inscribed radius, where no orientation of the footprint fits), 253 at exactly the
    inscribed radius, then ``253 * exp(-cost_scaling * (d - inscribed))`` out to
    ``inflation_radius`` and 0 beyond. The lethal radius is the inscribed radius on
    purpose: any larger and 0.6 m corridors close; the gradient keeps paths centred and
    the exact footprint check (:meth:`Costmap.footprint_collides`) does the rest.
    Dynamic obstacles farther than ``inflation_radius`` from a cell may be left out of
    its ``distance`` (they cannot change its cost); static ones never are.

Scan updates re-inflate only the window whose dynamic obstacles changed, so one update
costs about a millisecond on the vg12 map instead of a full-map distance transform.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from eva_missions.geometry import wrap_angles
from eva_missions.gridmap import FREE, UNKNOWN, GridMap
from eva_missions.perception.occupancy import veiled_beams
from eva_missions.robot import WAFFLE_PI, RobotSpec
from sim_backend.scan_motion import ScanMotion, to_stamp

LETHAL = 254
NO_INFORMATION = 255
INSCRIBED = 253

Pose = Sequence[float]  # (x, y, yaw) in map coordinates
_NO_CELLS = (np.zeros(0, dtype=int), np.zeros(0, dtype=int))


class Costmap:
    """Static + dynamic obstacle layers, inflated; see the module docstring for semantics.

    ``obstacle_range``: LiDAR returns farther than this are not marked (they still clear).
    ``raytrace_range``: rays clear free space up to this distance at most; rays with no
    return (inf/nan, or at ``range_max``) clear up to ``min(range_max, raytrace_range)``.
    ``static_match_radius``: a return this close to a static obstacle is taken to be that
    obstacle seen with range noise or a pose error, and is not marked, so noisy scans of
    walls do not narrow corridors. At about the inscribed radius this hides next to
    nothing: cells that close to a wall are lethal anyway. (With 0.1 m, a 0.1 rad
    heading error of the localisation at a corner of a 0.6 m corridor marked the walls
    and cost recoveries.) ``static_match_frac``: the radius grows by this share of the
    return's range, because a real scanner's error does (the LDS-01: +-5 % beyond 0.5 m;
    a wall seen 2.5 m away can come back 0.2 m off it, which the fixed radius took for a
    new obstacle narrowing the passage).
    ``veil_min_angle_deg``: returns that float between a nearer and a farther surface
    (mixed pixels: a beam's footprint split over an edge and the wall behind it) are
    dropped, by the test of ROS ``laser_filters``' ScanShadowsFilter that a ROS robot runs
    before its costmap (:func:`eva_missions.perception.occupancy.veiled_beams`; 0: keep
    them). One such return in the middle of a 0.6 m corridor's turn closed it for the
    datasheet LiDAR (0/10 runs through; 10/10 with the filter). The price is the
    filter's: an object one beam wide in front of a far background is dropped until the
    robot is close enough for two beams to hit it.
    """

    def __init__(
        self,
        static: GridMap,
        robot: RobotSpec = WAFFLE_PI,
        inflation_radius: float = 0.5,
        cost_scaling: float = 10.0,
        *,
        obstacle_range: float = 2.5,
        raytrace_range: float = 3.0,
        static_match_radius: float = 0.15,
        static_match_frac: float = 0.06,
        veil_min_angle_deg: float = 10.0,
    ) -> None:
        if inflation_radius < robot.inscribed_radius:
            raise ValueError("inflation_radius must be at least the robot's inscribed radius")
        self.map = static
        self.robot = robot
        self.resolution = float(static.resolution)
        self.origin = (float(static.origin[0]), float(static.origin[1]))
        self.inflation_radius = float(inflation_radius)
        self.cost_scaling = float(cost_scaling)
        self.obstacle_range = float(obstacle_range)
        self.raytrace_range = float(raytrace_range)
        self.veil_min_angle_deg = float(veil_min_angle_deg)
        self.unknown = static.grid == UNKNOWN
        self.static_obstacle = static.grid != FREE
        self.dynamic = np.zeros(static.grid.shape, dtype=bool)
        self.static_distance = _edge_distance(self.static_obstacle, self.resolution, pad=True)
        self.static_cost = self._cost_of(self.static_distance, self.unknown)
        self.distance = self.static_distance.copy()
        self.cost = self.static_cost.copy()
        # Where a LiDAR return is explained by the static map (see class docstring).
        self._near_static = self.static_distance <= static_match_radius
        self._match_radius = static_match_radius
        self._match_frac = static_match_frac
        # Cap for windowed dynamic distance transforms: beyond it the cost is 0 anyway.
        self._cap_cells = int(math.ceil(self.inflation_radius / self.resolution)) + 2
        self.revision = 0  # bumped on every change of ``cost``
        self.search_box = _box_of(self.static_cost < LETHAL)

    # -- queries -------------------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        rows, cols = self.static_obstacle.shape
        return (int(rows), int(cols))

    @property
    def obstacle(self) -> np.ndarray:
        """Boolean obstacle grid: static (occupied or unknown) or dynamic."""
        return self.static_obstacle | self.dynamic

    def world_to_cell(self, x: float, y: float) -> tuple[int, int]:
        """The cell holding a map point (scalar arithmetic: this is called every step)."""
        res = self.resolution
        return math.floor((x - self.origin[0]) / res), math.floor((y - self.origin[1]) / res)

    def in_bounds(self, ix: int, iy: int) -> bool:
        return 0 <= ix < self.shape[1] and 0 <= iy < self.shape[0]

    def cost_at(self, x: float, y: float) -> int:
        """Cost of the cell holding a map point; off the map is NO_INFORMATION."""
        ix, iy = self.world_to_cell(x, y)
        return int(self.cost[iy, ix]) if self.in_bounds(ix, iy) else NO_INFORMATION

    def distance_at(self, x: float, y: float) -> float:
        """Obstacle distance (m) of the cell holding a map point; 0 off the map."""
        ix, iy = self.world_to_cell(x, y)
        return float(self.distance[iy, ix]) if self.in_bounds(ix, iy) else 0.0

    def is_free(self, x: float, y: float) -> bool:
        """True when the robot's centre may stand here: on the map and not lethal."""
        return self.cost_at(x, y) < LETHAL

    def footprint_collides(self, pose: Pose, padding: float = 0.0, dynamic: bool = True) -> bool:
        """True when the robot rectangle at ``pose`` overlaps an obstacle cell.

        Exact rectangle/square overlap (separating axis test) against every obstacle
        cell (static, and dynamic unless ``dynamic`` is False); touching is not overlap.
        Leaving the map counts as a collision. ``padding`` grows the rectangle on all
        sides (a safety margin for planning-time checks).
        """
        return bool(self.footprints_collide(np.asarray(pose, float)[None, :], padding, dynamic)[0])

    def footprints_collide(
        self, poses: np.ndarray, padding: float = 0.0, dynamic: bool = True
    ) -> np.ndarray:
        """Vectorised :meth:`footprint_collides` for an ``(N, 3)`` array of poses.

        Poses whose cell is clear of every obstacle by more than the footprint's reach
        (read off ``distance``) are answered without the exact test, with the same result.
        """
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        hl = self.robot.length / 2.0 + padding
        hw = self.robot.width / 2.0 + padding
        near = self._maybe_touching(poses, math.hypot(hl, hw), dynamic)
        if near is None:
            return self._exact_collide(poses, hl, hw, dynamic)
        hits = np.zeros(len(poses), dtype=bool)
        if near.any():
            hits[near] = self._exact_collide(poses[near], hl, hw, dynamic)
        return hits

    def _maybe_touching(self, poses: np.ndarray, reach: float, dynamic: bool) -> np.ndarray | None:
        """Per pose: may a footprint of radius ``reach`` overlap an obstacle? None: unknown.

        ``distance`` holds, per cell, the centre-to-centre distance to the nearest obstacle
        cell minus half a cell (exact Euclidean transform; off the map counts). A pose is
        within ``res / sqrt 2`` of its cell centre and an obstacle square's points within
        ``res / sqrt 2`` of its centre, so a footprint that reaches an obstacle square has
        ``distance < reach + sqrt(2) * res - res / 2``. The distance field is only trusted
        out to ``inflation_radius`` (farther dynamic obstacles may be left out of it).
        """
        res = self.resolution
        threshold = reach + (math.sqrt(2.0) - 0.5) * res + 1e-6
        if threshold >= self.inflation_radius:
            return None
        field = self.distance if dynamic else self.static_distance
        # First all poses at once: within `spread` of the middle one, so its clearance
        # minus `spread` bounds theirs (one lookup for a whole clear arc).
        mid = poses[len(poses) // 2]
        spread = float(np.hypot(poses[:, 0] - mid[0], poses[:, 1] - mid[1]).max())
        if threshold + spread < self.inflation_radius:
            cx, cy = self.world_to_cell(float(mid[0]), float(mid[1]))
            if self.in_bounds(cx, cy) and field[cy, cx] > threshold + spread:
                return np.zeros(len(poses), dtype=bool)
        ix = np.floor((poses[:, 0] - self.origin[0]) / res).astype(np.intp)
        iy = np.floor((poses[:, 1] - self.origin[1]) / res).astype(np.intp)
        ny, nx = self.shape
        inside = (ix >= 0) & (iy >= 0) & (ix < nx) & (iy < ny)
        clear = np.zeros(len(poses), dtype=bool)
        clear[inside] = field[iy[inside], ix[inside]] > threshold
        return ~clear

    def _exact_collide(self, poses: np.ndarray, hl: float, hw: float, dynamic: bool) -> np.ndarray:
        """The exact separating-axis test of :meth:`footprints_collide`."""
        reach = math.hypot(hl, hw) + self.resolution
        ox, oy, res = self.origin[0], self.origin[1], self.resolution
        ny, nx = self.shape
        lo = poses[:, :2].min(axis=0) - reach
        hi = poses[:, :2].max(axis=0) + reach
        ix0 = max(math.floor((lo[0] - ox) / res), 0)
        iy0 = max(math.floor((lo[1] - oy) / res), 0)
        ix1 = min(math.floor((hi[0] - ox) / res), nx - 1)
        iy1 = min(math.floor((hi[1] - oy) / res), ny - 1)
        off_map = _leaves_map(poses, hl, hw, (ox, ox + nx * res, oy, oy + ny * res))
        if ix1 < ix0 or iy1 < iy0:
            return off_map
        window = self.static_obstacle[iy0 : iy1 + 1, ix0 : ix1 + 1]
        if dynamic:
            window = window | self.dynamic[iy0 : iy1 + 1, ix0 : ix1 + 1]
        cy, cx = np.nonzero(window)
        if cx.size == 0:
            return off_map
        wx = ox + (cx + ix0 + 0.5) * res
        wy = oy + (cy + iy0 + 0.5) * res
        return off_map | _rect_hits_cells(poses, hl, hw, wx, wy, 0.5 * res)

    # -- updates -------------------------------------------------------------------------
    def update_from_scan(
        self,
        pose: Pose,
        ranges: np.ndarray,
        angle_min: float,
        angle_increment: float,
        range_max: float,
        motion: ScanMotion | None = None,
    ) -> None:
        """Clear free space along each beam, then mark its return, in the dynamic layer.

        With ``motion`` the scan is de-skewed: each return is placed from where the robot
        was when its beam was taken, and the beams clear along their true headings (their
        origins' few centimetres of travel are left out of the clearing).

        A finite range below ``range_max`` is a return: cells up to one cell short of it
        are cleared and its cell is marked (when within ``obstacle_range`` and not
        explained by the static map); a mixed pixel (see the class docstring) does
        neither. inf, nan, non-positive or ``range_max`` readings
        are no return: the beam clears up to ``min(range_max, raytrace_range)``.
        """
        x, y, yaw = (float(v) for v in pose)
        r = np.asarray(ranges, dtype=float).ravel()
        with np.errstate(invalid="ignore"):
            hit = np.isfinite(r) & (r > 0.0) & (r < range_max)
        # A mixed pixel neither marks nor clears: its range is no surface's, and the
        # nearer surface its beam partly hit may lie anywhere short of it.
        veiled = veiled_beams(r, angle_increment, self.veil_min_angle_deg)
        hit &= ~veiled
        free_len = np.where(hit, r - self.resolution, min(range_max, self.raytrace_range))
        free_len[veiled] = 0.0
        free_len = np.minimum(free_len, self.raytrace_range)
        skew0, skew_per_beam = motion.heading_skew(r.size) if motion is not None else (0.0, 0.0)
        cleared = self._clear_beams(
            x, y, yaw, angle_min + skew0, angle_increment + skew_per_beam, free_len
        )
        seen = np.flatnonzero(hit & (r <= self.obstacle_range))
        marked = self._mark(
            *self._returns(x, y, yaw, angle_min + angle_increment * seen, r[seen], seen, motion),
            r[seen],
        )
        # A cell cleared and marked again by the same scan has not changed.
        width = self.shape[1]
        cleared_flat = cleared[0] * width + cleared[1]
        new = ~np.isin(marked[0] * width + marked[1], cleared_flat)
        gone = ~self.dynamic[cleared]
        rows = np.concatenate([cleared[0][gone], marked[0][new]])
        cols = np.concatenate([cleared[1][gone], marked[1][new]])
        if rows.size:
            self._reinflate(rows.min(), rows.max() + 1, cols.min(), cols.max() + 1)

    def clear_dynamic(self) -> None:
        """Empty the dynamic layer (the clear-costmap recovery); the static layer stays."""
        self.dynamic[:] = False
        self.distance[:] = self.static_distance
        self.cost[:] = self.static_cost
        self.revision += 1

    def mark_cells(self, ix: np.ndarray, iy: np.ndarray) -> None:
        """Mark cells in the dynamic layer directly (tests and injected obstacles)."""
        ix, iy = np.asarray(ix, int).ravel(), np.asarray(iy, int).ravel()
        ok = (ix >= 0) & (iy >= 0) & (ix < self.shape[1]) & (iy < self.shape[0])
        ix, iy = ix[ok], iy[ok]
        if ix.size:
            self.dynamic[iy, ix] = True
            self._reinflate(iy.min(), iy.max() + 1, ix.min(), ix.max() + 1)

    # -- internals -----------------------------------------------------------------------
    def _cost_of(self, distance: np.ndarray, unknown: np.ndarray) -> np.ndarray:
        """Cost values for a distance field (see module docstring)."""
        r_in = self.robot.inscribed_radius
        grad = INSCRIBED * np.exp(-self.cost_scaling * (distance - r_in))
        cost = np.where(distance > self.inflation_radius, 0.0, np.minimum(grad, INSCRIBED))
        cost = np.where(distance < r_in, LETHAL, cost).astype(np.uint8)
        cost[unknown] = NO_INFORMATION
        return cost

    def _window_around(self, x: float, y: float, radius: float) -> tuple[slice, slice]:
        ix0, iy0 = self.world_to_cell(x - radius, y - radius)
        ix1, iy1 = self.world_to_cell(x + radius, y + radius)
        ny, nx = self.shape
        return (slice(max(iy0, 0), min(iy1 + 1, ny)), slice(max(ix0, 0), min(ix1 + 1, nx)))

    @staticmethod
    def _returns(
        x: float,
        y: float,
        yaw: float,
        angles: np.ndarray,
        ranges: np.ndarray,
        index: np.ndarray,
        motion: ScanMotion | None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Map x, y of the returns of beams ``index`` (at ``angles`` in the robot frame)."""
        if motion is None:
            return x + ranges * np.cos(yaw + angles), y + ranges * np.sin(yaw + angles)
        local = ranges * np.cos(angles), ranges * np.sin(angles)
        bx, by = to_stamp(motion.beam_frames(index), *local)
        c, s = math.cos(yaw), math.sin(yaw)
        return x + c * bx - s * by, y + s * bx + c * by

    def _clear_beams(
        self,
        x: float,
        y: float,
        yaw: float,
        angle_min: float,
        increment: float,
        free_len: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Clear the dynamic cells some beam's free stretch passes through.

        Works from the (few) marked cells rather than by tracing every beam: a cell is
        cleared when a beam passes within half a cell diagonal of its centre and that
        beam's free stretch reaches the centre. Returns the cleared cells' (rows, cols).
        """
        n = free_len.size
        win = self._window_around(x, y, float(free_len.max(initial=0.0)) + self.resolution)
        rows, cols = np.nonzero(self.dynamic[win])
        if rows.size == 0 or n == 0 or increment <= 0:
            return _NO_CELLS
        rows, cols = rows + win[0].start, cols + win[1].start
        cx, cy = self.map.cell_to_world(cols, rows)
        dist = np.hypot(cx - x, cy - y)
        rel = np.mod(np.arctan2(cy - y, cx - x) - yaw - angle_min, 2.0 * np.pi)
        half = np.arcsin(np.minimum(1.0, self.resolution * math.sqrt(0.5) / np.maximum(dist, 1e-9)))
        k = min(int(math.ceil(float(half.max()) / increment)), n // 2)
        beam = np.rint(rel / increment).astype(int)[:, None] + np.arange(-k, k + 1)[None, :]
        if n * increment >= 2.0 * np.pi - 1e-6:  # a full circle: beam indices wrap
            valid = np.ones(beam.shape, dtype=bool)
            beam = np.mod(beam, n)
        else:
            valid = (beam >= 0) & (beam < n)
            beam = np.clip(beam, 0, n - 1)
        off = np.abs(wrap_angles(rel[:, None] - beam * increment))
        through = valid & (off <= half[:, None]) & (free_len[beam] >= dist[:, None])
        clear = through.any(axis=1)
        self.dynamic[rows[clear], cols[clear]] = False
        return rows[clear], cols[clear]

    def _mark(
        self, px: np.ndarray, py: np.ndarray, ranges: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mark returns not explained by the static map; the newly set (rows, cols).

        With ``ranges``, a return is explained within ``static_match_radius +
        static_match_frac * range`` of a static obstacle (see the class docstring)."""
        ix, iy = self.map.world_to_cell(px, py)
        ok = self.map.in_bounds(ix, iy)
        ix, iy = ix[ok], iy[ok]
        if ranges is None or self._match_frac <= 0.0:
            explained = self._near_static[iy, ix]
        else:
            reach = self._match_radius + self._match_frac * np.asarray(ranges)[ok]
            explained = self.static_distance[iy, ix] <= reach
        fresh = ~explained & ~self.dynamic[iy, ix]
        self.dynamic[iy[fresh], ix[fresh]] = True
        return iy[fresh], ix[fresh]

    def _reinflate(self, r0: int, r1: int, c0: int, c1: int) -> None:
        """Recompute distance and cost where a change in rows r0:r1, cols c0:c1 can reach."""
        ny, nx = self.shape
        m = self._cap_cells
        a = (slice(max(r0 - m, 0), min(r1 + m, ny)), slice(max(c0 - m, 0), min(c1 + m, nx)))
        # Obstacles up to one cap beyond the affected window can still be nearest to it.
        b = (
            slice(max(r0 - 2 * m, 0), min(r1 + 2 * m, ny)),
            slice(max(c0 - 2 * m, 0), min(c1 + 2 * m, nx)),
        )
        dyn = _edge_distance(self.dynamic[b], self.resolution, pad=False)
        inner = (
            slice(a[0].start - b[0].start, a[0].stop - b[0].start),
            slice(a[1].start - b[1].start, a[1].stop - b[1].start),
        )
        dist = np.minimum(self.static_distance[a], dyn[inner])
        self.distance[a] = dist
        self.cost[a] = self._cost_of(dist, self.unknown[a])
        self.revision += 1


def _box_of(mask: np.ndarray) -> tuple[slice, slice]:
    """(rows, cols) slices of the bounding box of ``mask``, one cell of margin."""
    iy, ix = np.nonzero(mask)
    if iy.size == 0:
        return (slice(0, 0), slice(0, 0))
    ny, nx = mask.shape
    return (
        slice(max(iy.min() - 1, 0), min(iy.max() + 2, ny)),
        slice(max(ix.min() - 1, 0), min(ix.max() + 2, nx)),
    )


def _edge_distance(obstacle: np.ndarray, resolution: float, pad: bool) -> np.ndarray:
    """Per-cell distance (m) to the nearest obstacle cell boundary (module docstring).

    ``pad`` surrounds the grid with obstacles (off the map is solid). Without padding,
    a grid with no obstacle at all gets +inf everywhere.
    """
    src: np.ndarray = (~obstacle).astype(np.uint8)
    if pad:
        src = cv2.copyMakeBorder(src, 1, 1, 1, 1, cv2.BORDER_CONSTANT, value=0)
    elif not obstacle.any():
        return np.full(obstacle.shape, np.inf, dtype=np.float32)
    d = cv2.distanceTransform(src, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    if pad:
        d = d[1:-1, 1:-1]
    return np.maximum(d * resolution - 0.5 * resolution, 0.0).astype(np.float32)


def _leaves_map(
    poses: np.ndarray, hl: float, hw: float, extent: tuple[float, float, float, float]
) -> np.ndarray:
    """Per pose: does the rectangle's bounding box reach outside the map extent?"""
    c, s = np.abs(np.cos(poses[:, 2])), np.abs(np.sin(poses[:, 2]))
    ex, ey = hl * c + hw * s, hl * s + hw * c
    xmin, xmax, ymin, ymax = extent
    x, y = poses[:, 0], poses[:, 1]
    return (x - ex < xmin) | (x + ex > xmax) | (y - ey < ymin) | (y + ey > ymax)


def _rect_hits_cells(
    poses: np.ndarray, hl: float, hw: float, wx: np.ndarray, wy: np.ndarray, h: float
) -> np.ndarray:
    """Per pose: does the oriented rectangle overlap any axis-aligned cell square?

    Separating axis test with the rectangle's two axes and the map's two axes; the
    result is an ``(N,)`` bool array over the ``(N, M)`` pose/cell pairs.
    """
    c = np.cos(poses[:, 2])[:, None]
    s = np.sin(poses[:, 2])[:, None]
    dx = wx[None, :] - poses[:, 0:1]
    dy = wy[None, :] - poses[:, 1:2]
    ac, as_ = np.abs(c), np.abs(s)
    cell_on_rect_axes = h * (ac + as_)
    along = np.abs(c * dx + s * dy) < hl + cell_on_rect_axes
    across = np.abs(-s * dx + c * dy) < hw + cell_on_rect_axes
    map_x = np.abs(dx) < hl * ac + hw * as_ + h
    map_y = np.abs(dy) < hl * as_ + hw * ac + h
    return (along & across & map_x & map_y).any(axis=1)
