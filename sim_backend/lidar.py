"""2D LiDAR model (LDS-01 on the TurtleBot3 Waffle Pi) and a vectorised ray caster.

Walls come from the static occupancy grid: every cell that is not FREE (OCCUPIED or
UNKNOWN) is solid, as is everything off the map. World obstacles are intersected
exactly (ray/box, ray/circle) rather than through the grid. Objects no taller than
the LiDAR plane (``WAFFLE_PI.lidar_height``) are invisible to it.

The grid caster (:class:`GridCaster`) is an exact DDA done for all rays at once: every
ray's steps along its major axis are looked up in one ``(rays, steps)`` array pass, and
the first step into a solid cell is the hit. It also serves the camera, and casts
many poses in one call (e.g. expected ranges for particles).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace

import numpy as np

from eva_missions.gridmap import FREE, GridMap
from eva_missions.robot import WAFFLE_PI
from sim_backend.geometry import Obstacle, ObstacleSet

Pose = Sequence[float]  # (x, y, yaw) in map coordinates

# Range resolution and noise of the accuracy settings in the corridor study (system brief).
_PRESETS: dict[str, dict[str, float]] = {
    "standard": {"grid_cell": 0.05, "range_resolution": 0.015, "noise_std": 0.01},
    "high": {"grid_cell": 0.02, "range_resolution": 0.005, "noise_std": 0.004},
}


@dataclass(frozen=True)
class LidarConfig:
    """LiDAR settings. Ranges in metres, ``rate_hz`` scans per second.

    ``range_resolution`` is the quantisation step of reported ranges (0 = none),
    ``noise_std`` the standard deviation of the Gaussian range noise, ``grid_cell`` the
    occupancy-grid cell size that goes with this accuracy setting (used by mapping, not
    by the caster). Invalid values raise ``ValueError`` naming the field.
    """

    beams: int = 360
    range_min: float = 0.12
    range_max: float = 3.5
    range_resolution: float = 0.015
    noise_std: float = 0.01
    grid_cell: float = 0.05
    rate_hz: float = 5.0

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"lidar {f.name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"lidar {f.name} must be finite, got {value!r}")
        if not isinstance(self.beams, int) or self.beams < 1:
            raise ValueError(f"lidar beams must be an integer >= 1, got {self.beams!r}")
        if self.range_min < 0:
            raise ValueError(f"lidar range_min must be >= 0 m, got {self.range_min}")
        if self.range_max <= self.range_min:
            raise ValueError(
                f"lidar range_max ({self.range_max}) must be greater than range_min "
                f"({self.range_min})"
            )
        for name in ("range_resolution", "noise_std"):
            if getattr(self, name) < 0:
                raise ValueError(f"lidar {name} must be >= 0, got {getattr(self, name)}")
        for name in ("grid_cell", "rate_hz"):
            if getattr(self, name) <= 0:
                raise ValueError(f"lidar {name} must be > 0, got {getattr(self, name)}")

    @classmethod
    def preset(cls, name: str) -> LidarConfig:
        """The ``"standard"`` or ``"high"`` accuracy setting of the corridor study."""
        if name not in _PRESETS:
            raise ValueError(f"unknown lidar preset {name!r}; known: {sorted(_PRESETS)}")
        return cls(**_PRESETS[name])

    @classmethod
    def from_mapping(cls, data: Mapping[str, object]) -> LidarConfig:
        """Build from a mapping such as a world file's ``lidar:`` section.

        An optional ``preset`` key picks the starting values, other keys override
        them. Unknown keys and bad values raise ``ValueError`` with the key's name.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"lidar settings must be a mapping, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(str(k) for k in data if k not in known and k != "preset")
        if unknown:
            raise ValueError(
                f"unknown lidar setting(s) {unknown}; known: ['preset'] + {sorted(known)}"
            )
        base = cls.preset(str(data["preset"])) if "preset" in data else cls()
        overrides = {k: v for k, v in data.items() if k != "preset"}
        if isinstance(overrides.get("beams"), float) and float(overrides["beams"]).is_integer():
            overrides["beams"] = int(overrides["beams"])  # YAML "360.0" is still 360 beams
        return replace(base, **overrides)

    @property
    def angle_increment(self) -> float:
        return 2 * math.pi / self.beams


class GridCaster:
    """Vectorised ray casting against a boolean solid grid (``solid[iy, ix]``).

    Everything off the grid counts as solid, so every ray ends by the map's edge.

    Method: each ray steps along its *major* axis (the one its direction is closer
    to), one cell boundary per step. Between two major crossings the other coordinate
    moves by at most one cell, so the ray enters at most two cells per step: the one
    ahead of the major boundary and, if it crossed a minor boundary first, the one
    beside it, behind the major boundary. Precomputed tables hold, per cell, whether it
    or that neighbour is solid, so one lookup per ray and step (all rays and steps at
    once) finds the first solid cell, exactly as a cell-by-cell DDA would. Rays go in
    windows of ``WINDOW`` metres, so a ray that hits early never pays for the rest
    (long camera rays).
    """

    WINDOW = 4.0
    # Upper bound on elements of one (rays x steps) work array, to bound memory.
    MAX_ELEMENTS = 1 << 20

    def __init__(self, solid: np.ndarray, resolution: float, origin: tuple[float, float]):
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.height, self.width = solid.shape
        # Solid padding wider than a window's reach (a diagonal ray's steps cover up to
        # sqrt(2) x the window): every cell a window looks up, for a ray that starts on
        # the map, then lies on the padded grid.
        self._pad = int(math.ceil(1.5 * self.WINDOW / self.resolution)) + 4
        padded = np.pad(np.asarray(solid, dtype=bool), self._pad, constant_values=True)
        self._rows, self._cols = padded.shape
        self._solid = padded.ravel()
        # Four layouts, one per kind of ray: y-major rays use the grid row-major and
        # x-major rays its transpose, so that the minor coordinate is the fast index and
        # one float expression linear in the step gives a cell's flat index; and each
        # comes for rays going backwards (-1) and forwards (+1) along its major axis.
        # "hit" = the cell or its neighbour on the side the ray comes from is solid,
        # "code" = bit 0: the cell is solid, bit 1: that neighbour is.
        hit, code = zip(*(_step_tables(grid, direction) for grid in (padded, padded.T)
                          for direction in (-1, 1)), strict=True)
        self._hit, self._code = np.concatenate(hit), np.concatenate(code)
        n = padded.size
        self._offsets = np.arange(4, dtype=float) * n  # layout = 2 * x_major + forward
        self._strides = np.array([-self._cols, self._cols, -self._rows, self._rows], float)
        self._steps = np.arange(int(math.ceil(self.WINDOW / self.resolution)) + 3, dtype=float)

    @classmethod
    def from_map(cls, static: GridMap) -> GridCaster:
        """Caster for a map whose non-FREE cells (OCCUPIED and UNKNOWN) are solid."""
        return cls(static.grid != FREE, static.resolution, static.origin)

    def cast(
        self, ox: np.ndarray | float, oy: np.ndarray | float, angles: np.ndarray | None,
        max_range: float, directions: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the first solid cell along each ray, and which face it hit.

        Rays start at ``(ox, oy)`` (scalars: one origin for all, or arrays) along
        ``angles`` (or unit ``directions`` ``(dx, dy)``), all broadcast to 1-D. Returns
        ``(dist, y_face)``: ``dist`` in metres (``0`` if the ray starts in a solid cell or
        off the map, ``inf`` if nothing within ``max_range``), ``y_face`` True where the
        ray entered through a horizontal (constant-y) cell boundary.
        """
        if directions is None:
            angles = np.asarray(angles, dtype=float)
            directions = (np.cos(angles), np.sin(angles))
        dx, dy = (np.asarray(d, dtype=float).ravel() for d in directions)
        res, (x0, y0), pad = self.resolution, self.origin, self._pad
        if np.ndim(ox) == 0 and np.ndim(oy) == 0:  # one shared origin: scalar work
            gx, gy = (float(ox) - x0) / res + pad, (float(oy) - y0) / res + pad
            ix = min(max(int(gx), 0), self._cols - 1)  # off the map clips onto the padding
            iy = min(max(int(gy), 0), self._rows - 1)
            if self._solid[iy * self._cols + ix]:
                return np.zeros(dx.size), np.zeros(dx.size, dtype=bool)
            return self._march(gx, gy, dx, dy, max_range)
        ox, oy, dx, dy = (np.ravel(a) for a in np.broadcast_arrays(ox, oy, dx, dy))
        gx, gy = (ox - x0) / res + pad, (oy - y0) / res + pad  # padded-grid cell units
        ix = np.clip(gx, 0, self._cols - 1).astype(np.intp)
        iy = np.clip(gy, 0, self._rows - 1).astype(np.intp)
        free = np.flatnonzero(~self._solid[iy * self._cols + ix])
        if free.size == dx.size:
            return self._march(gx, gy, dx, dy, max_range)
        dist, y_face = np.zeros(dx.size), np.zeros(dx.size, dtype=bool)
        if free.size:
            dist[free], y_face[free] = self._march(gx[free], gy[free], dx[free], dy[free],
                                                   max_range)
        return dist, y_face

    def _march(
        self, gx: np.ndarray | float, gy: np.ndarray | float, dx: np.ndarray, dy: np.ndarray,
        max_range: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Cast rays that start in free cells, window by window until all have hit."""
        stop = min(self.WINDOW, max_range)
        dist, y_face = self._chunked(gx, gy, dx, dy, 0.0, stop)
        while stop < max_range:
            todo = np.flatnonzero(np.isinf(dist))
            if not todo.size:
                break
            start, stop = stop, min(stop + self.WINDOW, max_range)
            g = (gx, gy) if np.ndim(gx) == 0 else (gx[todo], gy[todo])
            dist[todo], y_face[todo] = self._chunked(*g, dx[todo], dy[todo], start, stop)
        return dist, y_face

    def _chunked(
        self, gx: np.ndarray | float, gy: np.ndarray | float, dx: np.ndarray, dy: np.ndarray,
        start: float, stop: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_window` in batches small enough to bound the work arrays' memory."""
        n_steps = int(math.ceil((stop - start) / self.resolution)) + 3
        chunk = max(1, self.MAX_ELEMENTS // n_steps)
        if dx.size <= chunk:
            return self._window(gx, gy, dx, dy, start, stop, n_steps)
        parts = [
            self._window(*((gx, gy) if np.ndim(gx) == 0 else (gx[i:i + chunk], gy[i:i + chunk])),
                         dx[i:i + chunk], dy[i:i + chunk], start, stop, n_steps)
            for i in range(0, dx.size, chunk)
        ]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def _window(
        self, gx: np.ndarray | float, gy: np.ndarray | float, dx: np.ndarray, dy: np.ndarray,
        start: float, stop: float, n_steps: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """First solid cell entered with ``start <= t <= stop`` (metres), else ``inf``.

        Along the major axis ``a``, step ``k`` crosses a boundary at ``t_k = t0 + k * inv``
        (cells travelled) into a-cell ``c0 + step * k``, where the minor coordinate is
        ``b_k = b0 + k * slope``. In a layout with ``b`` as the fast index, that cell's
        flat index is ``floor(c0 * stride + b0 + k * (step * stride + slope))``. Steps
        before ``start`` were free (else the ray would have hit), so starting a step
        early is harmless.
        """
        res = self.resolution
        x_major = np.abs(dx) >= np.abs(dy)
        ga, gb = np.where(x_major, gx, gy), np.where(x_major, gy, gx)
        da, db = np.where(x_major, dx, dy), np.where(x_major, dy, dx)
        ahead = da > 0  # |da| >= 0.707: never 0
        layout = 2 * x_major + ahead
        inv = 1.0 / np.abs(da)  # cells travelled per major step
        floor_a = np.floor(ga)
        t_start = (floor_a + ahead - ga) / da  # to the first major boundary
        cell_a = floor_a + np.sign(da)  # the a-cell entered there
        if start > 0:
            k0 = np.maximum(np.floor(start / res / inv) - 1, 0)  # steps before the window
            t_start += k0 * inv
            cell_a += np.sign(da) * k0
        slope = db * inv  # minor-coordinate change per major step, |slope| <= 1
        b_start = gb + db * t_start
        step_stride = self._strides[layout]  # flat-index change per major step
        base = self._offsets[layout] + cell_a * np.abs(step_stride) + b_start
        idx = np.multiply(self._steps[:n_steps], (step_stride + slope)[:, None])
        idx += base[:, None]
        cells = idx.astype(np.intp)
        # Each step enters the cell ahead of the major boundary and, if it crosses a
        # minor boundary first, the cell beside it on the side it comes from (if it
        # doesn't, that neighbour is the previous cell: free). "hit" covers both.
        k = np.take(self._hit, cells, mode="clip").argmax(axis=1)  # first solid step
        code = np.take(self._code, cells[np.arange(k.size), k], mode="clip")
        via_minor = code > 1
        t_major = t_start + k * inv
        # Where the ray went in via the minor boundary, the t of that boundary instead
        # (never for db = 0, so the masked division never divides by 0).
        boundary = np.floor(b_start + k * slope) + (db < 0)
        t = np.divide(boundary - gb, db, out=t_major, where=via_minor) * res
        dist = np.where((code > 0) & (t <= stop), t, np.inf)
        # A y-boundary is the minor one of an x-major ray and the major one otherwise.
        return dist, via_minor == x_major


def _step_tables(grid: np.ndarray, direction: int) -> tuple[np.ndarray, np.ndarray]:
    """Flattened per-cell tables of ``grid`` for rays stepping ``direction`` (+-1) along
    its rows: ``hit`` = the cell or the one a row behind it is solid; ``code`` = bit 0
    the cell is solid, bit 1 the one behind is (off the grid counts as solid)."""
    behind = np.ones_like(grid)
    if direction > 0:
        behind[1:] = grid[:-1]
    else:
        behind[:-1] = grid[1:]
    code = grid.astype(np.uint8) | (behind.astype(np.uint8) << 1)
    return (grid | behind).ravel(), code.ravel()


class Lidar:
    """Simulated 2D LiDAR on a robot at ``pose``; beam ``i`` points at ``yaw + i * inc``.

    ``scan`` returns float32 ranges with Gaussian noise, quantised to the range
    resolution, ``inf`` where there is no valid return (nothing within ``range_max``,
    or closer than ``range_min``). The LiDAR sits at the robot's centre, in the plane
    ``height`` above the floor.
    """

    angle_min: float = 0.0

    def __init__(
        self,
        static: GridMap,
        obstacles: Sequence[Obstacle] = (),
        config: LidarConfig | None = None,
        rng: np.random.Generator | int | None = None,
        height: float = WAFFLE_PI.lidar_height,
    ):
        self.config = config or LidarConfig()
        self.height = float(height)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.caster = GridCaster.from_map(static)
        self.angles = np.arange(self.config.beams) * self.config.angle_increment
        self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        self.set_obstacles(obstacles)

    @property
    def angle_increment(self) -> float:
        return self.config.angle_increment

    @property
    def angle_max(self) -> float:
        return self.angle_min + (self.config.beams - 1) * self.angle_increment

    def set_obstacles(self, obstacles: Sequence[Obstacle]) -> None:
        """Replace the world obstacles; those not above the LiDAR plane are dropped."""
        self.obstacles = [ob for ob in obstacles if ob.height > self.height]
        self._obstacle_set = ObstacleSet(self.obstacles)

    def true_ranges(self, pose: Pose) -> np.ndarray:
        """Exact ranges (float32) at ``pose``: no noise, no quantisation, limits applied."""
        return self._limit(self._cast_one(float(pose[0]), float(pose[1]), float(pose[2])))

    def scan(self, pose: Pose) -> np.ndarray:
        """One measured scan (float32): true range + noise, quantised, limits applied."""
        ranges = self._cast_one(float(pose[0]), float(pose[1]), float(pose[2]))
        cfg = self.config
        if cfg.noise_std > 0:
            ranges = ranges + self.rng.normal(0.0, cfg.noise_std, ranges.shape)
        if cfg.range_resolution > 0:
            ranges = np.round(ranges / cfg.range_resolution) * cfg.range_resolution
        return self._limit(ranges)

    def cast(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """Exact distances (float64, ``(poses, beams)``) for one or many poses, no limits.

        Vectorised over poses too, e.g. for the expected ranges of particles; entries
        with nothing within ``range_max`` are ``inf``.
        """
        x, y, yaw = (np.atleast_1d(np.asarray(a, dtype=float)).ravel() for a in (x, y, yaw))
        if x.size == 1:
            return self._cast_one(float(x[0]), float(y[0]), float(yaw[0]))[None, :]
        beams = self.config.beams
        # Beam directions by rotating the fixed beam pattern: cheaper than cos/sin.
        c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
        dx = (c * self._cos - s * self._sin).ravel()
        dy = (s * self._cos + c * self._sin).ravel()
        ox, oy = np.repeat(x, beams), np.repeat(y, beams)
        dist, _ = self.caster.cast(ox, oy, None, self.config.range_max, directions=(dx, dy))
        near = self._obstacle_set.reachable(x, y, self.config.range_max)
        if len(near):
            dist = np.minimum(dist, near.nearest(ox, oy, dx, dy))
        return dist.reshape(x.size, beams)

    def _cast_one(self, x: float, y: float, yaw: float) -> np.ndarray:
        """:meth:`cast` for a single pose: one shared origin, which is cheaper."""
        c, s = math.cos(yaw), math.sin(yaw)
        dx = c * self._cos - s * self._sin
        dy = s * self._cos + c * self._sin
        dist, _ = self.caster.cast(x, y, None, self.config.range_max, directions=(dx, dy))
        near = self._obstacle_set.reachable(x, y, self.config.range_max)
        if len(near):
            dist = np.minimum(dist, near.nearest(x, y, dx, dy))
        return dist

    def _limit(self, ranges: np.ndarray) -> np.ndarray:
        cfg = self.config
        valid = (ranges >= cfg.range_min) & (ranges <= cfg.range_max)
        return np.where(valid, ranges, np.inf).astype(np.float32)
