"""2D LiDAR model (LDS-01 on the TurtleBot3 Waffle Pi) and a vectorised ray caster.

Walls come from the static occupancy grid: every cell that is not FREE (OCCUPIED or
UNKNOWN) is solid, as is everything off the map. World obstacles are intersected
exactly (ray/box, ray/circle) rather than through the grid. Objects no taller than
the LiDAR plane (``WAFFLE_PI.lidar_height``) are invisible to it.

The grid caster is a DDA done for all rays at once: instead of stepping one cell at a
time, it lists every x- and y-cell boundary a ray crosses within its range, looks up
the cell each crossing enters, and takes the nearest crossing that enters a solid
cell. That is exactly the first solid cell along the ray, at the price of a few
``(rays, cells)`` array passes.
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
    Rays are cast in windows of ``WINDOW`` metres; a ray that hits in the first window
    never pays for the rest (that matters for long camera rays).
    """

    WINDOW = 4.0
    # Upper bound on elements of one (rays x crossings) work array, to bound memory.
    MAX_ELEMENTS = 1 << 20

    def __init__(self, solid: np.ndarray, resolution: float, origin: tuple[float, float]):
        self.resolution = float(resolution)
        self.origin = (float(origin[0]), float(origin[1]))
        self.height, self.width = solid.shape
        # Solid padding wider than a window: every crossing inside a window of a ray that
        # starts on the map lands on the padded grid, so no index needs clipping.
        self._pad = int(math.ceil(self.WINDOW / self.resolution)) + 4
        padded = np.pad(np.asarray(solid, dtype=bool), self._pad, constant_values=True)
        self._rows, self._cols = padded.shape
        # The grid row-major (for y-boundary crossings) followed by its transpose (for
        # x-boundary crossings): in each, the coordinate that varies continuously along
        # the ray is the fast index, which lets one float expression give the flat index.
        self._flat = np.concatenate([padded.ravel(), padded.T.ravel()])
        self._steps = np.arange(int(math.ceil(self.WINDOW / self.resolution)) + 3, dtype=float)
        self._layouts: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @classmethod
    def from_map(cls, static: GridMap) -> GridCaster:
        """Caster for a map whose non-FREE cells (OCCUPIED and UNKNOWN) are solid."""
        return cls(static.grid != FREE, static.resolution, static.origin)

    def cast(
        self, ox: np.ndarray, oy: np.ndarray, angles: np.ndarray, max_range: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distance to the first solid cell along each ray, and which face it hit.

        ``ox, oy, angles`` broadcast to 1-D arrays of rays. Returns ``(dist, y_face)``:
        ``dist`` in metres (``0`` if the ray starts in a solid cell or off the map,
        ``inf`` if nothing within ``max_range``), ``y_face`` True where the ray entered
        through a horizontal (constant-y) cell boundary.
        """
        ox, oy, angles = (np.asarray(a, dtype=float).ravel() for a in (ox, oy, angles))
        if not ox.size == oy.size == angles.size:
            ox, oy, angles = (a.ravel() for a in np.broadcast_arrays(ox, oy, angles))
        n = ox.size
        # Ray origins in padded-grid cell units and directions, as [x, y, x]: the first
        # 2n entries are the stacked batch's "a" axis (x rows, then y rows), the last 2n
        # its "b" axis, both without copies.
        g = np.concatenate([ox - self.origin[0], oy - self.origin[1], ox - self.origin[0]])
        g = g / self.resolution + self._pad
        d = np.concatenate([np.cos(angles), np.sin(angles)])
        d = np.concatenate([d, d[:n]])
        # Origins off the map clip onto its solid padding.
        cell = np.clip(g[: 2 * n], 0, self._cols - 1).astype(np.intp)
        inside = self._flat[cell[n:] * self._cols + cell[:n]]
        dist = np.where(inside, 0.0, np.inf)
        y_face = np.zeros(n, dtype=bool)
        todo = np.flatnonzero(~inside)
        start = 0.0
        while todo.size and start < max_range:
            stop = min(start + self.WINDOW, max_range)
            n_cross = int(math.ceil((stop - start) / self.resolution)) + 3
            chunk = max(1, self.MAX_ELEMENTS // (2 * n_cross))
            for lo in range(0, todo.size, chunk):
                i = todo[lo : lo + chunk]
                if i.size == n:
                    ga, gb, da, db = g[: 2 * n], g[n:], d[: 2 * n], d[n:]
                else:
                    rows = np.concatenate([i, i + n, i])
                    g3, d3 = g[rows], d[rows]
                    ga, gb, da, db = g3[: 2 * i.size], g3[i.size :], d3[: 2 * i.size], d3[i.size :]
                t = self._crossings(ga, gb, da, db, start, stop, n_cross)
                tx, ty = t[: i.size], t[i.size :]
                dist[i] = np.minimum(tx, ty)
                y_face[i] = ty < tx
            todo = todo[np.isinf(dist[todo])]
            start = stop
        return dist, y_face

    def _crossings(
        self, ga: np.ndarray, gb: np.ndarray, da: np.ndarray, db: np.ndarray,
        start: float, stop: float, n_cross: int,
    ) -> np.ndarray:
        """Distance (m) at which each ray first crosses an ``a``-boundary into a solid
        cell within ``[start, stop]``, else ``inf``.

        ``a`` is the axis whose cell boundaries are crossed: x in the first half of the
        rows, y in the second; ``b`` is the other axis. Along a ray, crossing ``k`` lies
        at ``t0 + k * dt`` and enters ``a``-cell ``c0 + step * k`` at ``b``-coordinate
        ``b0 + k * db * dt``. In a grid laid out with ``b`` as the fast index, the flat
        index of that cell is ``floor(c0 * stride + b0 + k * (step * stride + db * dt))``:
        one multiply, add and cast per crossing. Crossings before ``start`` were free
        (the ray would have hit otherwise), so starting a little early is harmless.
        """
        res = self.resolution
        ahead = da >= 0
        step = np.where(ahead, 1.0, -1.0)
        inv = 1.0 / np.maximum(np.abs(da), 1e-12)  # cells between crossings
        # Past the first crossing, near-parallel rays step by at most 1e6 cells: their
        # next crossing is out of any range either way, and indices stay small.
        dt = np.minimum(inv, 1e6)
        first = np.floor(ga) + ahead  # nearest boundary ahead
        t_start = np.abs(first - ga) * inv  # cells travelled to it
        cell_a = first - ~ahead  # a-cell entered there
        if start > 0:
            k0 = np.maximum(np.floor(start / res / inv) - 1, 0)  # crossings before the window
            t_start += k0 * inv
            cell_a += step * k0
        b_start = gb + db * np.minimum(t_start, stop / res + 4)
        stride, offset = self._layout(ga.size)
        slope = step * stride + db * dt
        idx = np.multiply(self._steps[:n_cross], slope[:, None])
        idx += (cell_a * stride + b_start + offset)[:, None]
        hit = np.take(self._flat, idx.astype(np.intp), mode="clip")
        # t grows along a row, so the first True is the nearest; anything past the window
        # (including clipped indices of near-parallel rays) is rejected by the t check.
        t_hit = (t_start + hit.argmax(axis=1) * dt) * res
        return np.where(hit.any(axis=1) & (t_hit <= stop), t_hit, np.inf)

    def _layout(self, size: int) -> tuple[np.ndarray, np.ndarray]:
        """Per-row stride and offset into ``_flat`` for a stacked batch of ``size`` rows:
        x-crossings (first half) index the transposed grid stored after the row-major one.
        """
        if size not in self._layouts:
            half = size // 2
            stride = np.repeat([float(self._rows), float(self._cols)], [half, half])
            offset = np.repeat([float(self._rows * self._cols), 0.0], [half, half])
            self._layouts = {size: (stride, offset)}  # keep only the latest size
        return self._layouts[size]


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
        return self._limit(self.cast(pose[0], pose[1], pose[2])[0])

    def scan(self, pose: Pose) -> np.ndarray:
        """One measured scan (float32): true range + noise, quantised, limits applied."""
        ranges = self.cast(pose[0], pose[1], pose[2])[0]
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
        beams = self.config.beams
        ox, oy = np.repeat(x, beams), np.repeat(y, beams)
        angles = (yaw[:, None] + self.angles[None, :]).ravel()
        dist, _ = self.caster.cast(ox, oy, angles, self.config.range_max)
        near = self._obstacle_set
        if len(near) > 8:  # many obstacles: only test those in reach of some pose
            near = near.reachable(x, y, self.config.range_max)
        if len(near):
            origin = (x[0], y[0]) if x.size == 1 else (ox, oy)  # one origin is cheaper
            dist = np.minimum(dist, near.nearest(*origin, angles))
        return dist.reshape(x.size, beams)

    def _limit(self, ranges: np.ndarray) -> np.ndarray:
        cfg = self.config
        valid = (ranges >= cfg.range_min) & (ranges <= cfg.range_max)
        return np.where(valid, ranges, np.inf).astype(np.float32)
