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
from typing import Any

import numpy as np

from eva_missions.gridmap import FREE, GridMap
from eva_missions.robot import WAFFLE_PI
from sim_backend.geometry import Obstacle, ObstacleSet
from sim_backend.kinematics import hold_twist

Pose = Sequence[float]  # (x, y, yaw) in map coordinates

# The accuracy settings. ``ideal``: the corridor study's "standard" setting (system brief):
# constant Gaussian noise, nothing else; unit tests pin it. ``high``: the study's
# high-accuracy setting. ``standard``: the LDS-01 of the datasheet with the error sources
# of a real triangulation scanner (docs/simulator.md gives each value's source).
_PRESETS: dict[str, dict[str, Any]] = {
    "ideal": {"grid_cell": 0.05, "range_resolution": 0.015, "noise_std": 0.01},
    "high": {"grid_cell": 0.02, "range_resolution": 0.005, "noise_std": 0.004},
    "standard": {
        "grid_cell": 0.05,
        "range_resolution": 0.001,  # the driver reports whole millimetres
        "near_range": 0.5,  # the datasheet's two accuracy bands meet at 0.5 m
        "noise_std": 0.005,  # precision +-10 mm below 0.5 m, read as 2 sigma
        "noise_frac": 0.0175,  # precision +-3.5 % from 0.5 m, read as 2 sigma
        "bias_std": 0.0075,  # accuracy +-15 mm below 0.5 m, read as 2 sigma over units
        "bias_frac_std": 0.025,  # accuracy +-5 % from 0.5 m, read as 2 sigma over units
        "return_at_max": 0.95,  # a white target at range_max answers 95 % of the time
        "dropout_slope": 4.0,
        "footprint_deg": 0.5,
        "sweep": 1.0,  # one revolution per scan: the beams are not taken at one instant
    },
}
# Reflectivity of the reference target that ``return_at_max`` refers to (white paper,
# the usual target of rangefinder specifications).
REFERENCE_REFLECTIVITY = 0.9
# Exponent of the specular lobe of shiny surfaces (Phong): returns only near the normal.
_SHINY_LOBE = 20.0
_SHINY_DIFFUSE = 0.1  # share of a shiny surface's reflectivity that is diffuse
# Neighbouring beams whose ranges differ by more than this straddle an edge: their
# footprints are checked for a second surface (mixed pixels).
_EDGE_GAP = 0.05


@dataclass(frozen=True)
class LidarConfig:
    """LiDAR settings. Ranges in metres, ``rate_hz`` scans per second.

    ``range_resolution`` is the quantisation step of reported ranges (0 = none).
    Range noise is Gaussian with standard deviation ``noise_std`` below ``near_range``
    and ``noise_frac * range`` from there (``noise_frac = 0``: ``noise_std`` throughout).
    Each LiDAR unit has a systematic range error drawn once when it is made: an offset
    with standard deviation ``bias_std`` below ``near_range`` and a scale error with
    standard deviation ``bias_frac_std`` from there. ``return_at_max`` is the probability
    that a white target (reflectivity 0.9) at ``range_max`` seen head-on gives a return
    (1 = every beam returns whatever the surface); the probability falls with the
    received signal ``reflectivity * cos(incidence) / range**2`` as a logistic in its
    logarithm of slope ``dropout_slope``. ``footprint_deg`` is the beam's angular width:
    a beam whose footprint covers two surfaces reports a power-weighted mix of their
    ranges (0 = a thin ray). ``sweep`` is the fraction of the scan period over which
    the beams are taken (1: a rotating scanner, one revolution per scan, so a scan
    taken while driving is distorted; 0: all beams at the same instant).
    ``grid_cell`` is the occupancy-grid cell size that goes with this setting (used by
    mapping, not by the caster). Invalid values raise ``ValueError`` naming the field.
    """

    beams: int = 360
    range_min: float = 0.12
    range_max: float = 3.5
    range_resolution: float = 0.015
    noise_std: float = 0.01
    grid_cell: float = 0.05
    rate_hz: float = 5.0
    near_range: float = 0.5
    noise_frac: float = 0.0
    bias_std: float = 0.0
    bias_frac_std: float = 0.0
    return_at_max: float = 1.0
    dropout_slope: float = 4.0
    footprint_deg: float = 0.0
    sweep: float = 0.0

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
        for name in (
            "range_resolution",
            "noise_std",
            "noise_frac",
            "bias_std",
            "bias_frac_std",
            "footprint_deg",
            "near_range",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"lidar {name} must be >= 0, got {getattr(self, name)}")
        for name in ("grid_cell", "rate_hz", "dropout_slope"):
            if getattr(self, name) <= 0:
                raise ValueError(f"lidar {name} must be > 0, got {getattr(self, name)}")
        for name in ("return_at_max", "sweep"):
            value = getattr(self, name)
            if not 0.0 < value <= 1.0 and not (name == "sweep" and value == 0.0):
                raise ValueError(f"lidar {name} must be in (0, 1], got {value}")
        if self.footprint_deg >= 360.0 / self.beams * 4:
            raise ValueError(
                f"lidar footprint_deg must be under 4 beam spacings, got {self.footprint_deg}"
            )

    @classmethod
    def preset(cls, name: str) -> LidarConfig:
        """A named setting: ``"standard"`` (the LDS-01 datasheet and the error sources
        of a real scanner), ``"ideal"`` (constant noise only) or ``"high"``."""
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
        overrides: dict[str, Any] = {k: v for k, v in data.items() if k != "preset"}
        if isinstance(overrides.get("beams"), float) and float(overrides["beams"]).is_integer():
            overrides["beams"] = int(overrides["beams"])  # YAML "360.0" is still 360 beams
        return replace(base, **overrides)

    @property
    def realistic(self) -> bool:
        """Whether any error source beyond plain noise and quantisation is on."""
        return bool(
            self.noise_frac
            or self.bias_std
            or self.bias_frac_std
            or self.return_at_max < 1.0
            or self.footprint_deg
            or self.sweep
        )

    def noise_sigma(self, ranges: np.ndarray) -> np.ndarray:
        """Standard deviation of the range noise at each range (metres)."""
        if not self.noise_frac:
            return np.full(np.shape(ranges), self.noise_std)
        return np.where(ranges < self.near_range, self.noise_std, self.noise_frac * ranges)

    def return_probability(self, ranges: np.ndarray, signal_factor: np.ndarray) -> np.ndarray:
        """Probability of a return at ``ranges`` from surfaces whose
        ``reflectivity * cos(incidence)`` is ``signal_factor`` (1 where there is no
        dropout model)."""
        if self.return_at_max >= 1.0:
            return np.ones(np.shape(ranges))
        q = self.return_at_max
        reference = REFERENCE_REFLECTIVITY / self.range_max**2
        s50 = reference * ((1.0 - q) / q) ** (1.0 / self.dropout_slope)
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            signal = np.maximum(signal_factor, 1e-12) / np.maximum(ranges, 1e-6) ** 2
            p = 1.0 / (1.0 + (s50 / signal) ** self.dropout_slope)
        return np.nan_to_num(p, nan=0.0)

    @property
    def angle_increment(self) -> float:
        return 2 * math.pi / self.beams


def _take(values: np.ndarray | float, index: np.ndarray | slice) -> np.ndarray | float:
    """``values[index]``; a scalar (one origin shared by every ray) stays as it is."""
    return values if np.ndim(values) == 0 else np.asarray(values)[index]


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
        hit, code = zip(
            *(
                _step_tables(grid, direction)
                for grid in (padded, padded.T)
                for direction in (-1, 1)
            ),
            strict=True,
        )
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
        self,
        ox: np.ndarray | float,
        oy: np.ndarray | float,
        angles: np.ndarray | None,
        max_range: float,
        directions: tuple[np.ndarray, np.ndarray] | None = None,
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
        rx, ry, dx, dy = (np.ravel(a) for a in np.broadcast_arrays(ox, oy, dx, dy))
        ax, ay = (rx - x0) / res + pad, (ry - y0) / res + pad  # padded-grid cell units
        cols = np.clip(ax, 0, self._cols - 1).astype(np.intp)
        rows = np.clip(ay, 0, self._rows - 1).astype(np.intp)
        free = np.flatnonzero(~self._solid[rows * self._cols + cols])
        if free.size == dx.size:
            return self._march(ax, ay, dx, dy, max_range)
        dist, y_face = np.zeros(dx.size), np.zeros(dx.size, dtype=bool)
        if free.size:
            dist[free], y_face[free] = self._march(
                ax[free], ay[free], dx[free], dy[free], max_range
            )
        return dist, y_face

    def _march(
        self,
        gx: np.ndarray | float,
        gy: np.ndarray | float,
        dx: np.ndarray,
        dy: np.ndarray,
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
            dist[todo], y_face[todo] = self._chunked(
                _take(gx, todo), _take(gy, todo), dx[todo], dy[todo], start, stop
            )
        return dist, y_face

    def _chunked(
        self,
        gx: np.ndarray | float,
        gy: np.ndarray | float,
        dx: np.ndarray,
        dy: np.ndarray,
        start: float,
        stop: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_window` in batches small enough to bound the work arrays' memory."""
        n_steps = int(math.ceil((stop - start) / self.resolution)) + 3
        chunk = max(1, self.MAX_ELEMENTS // n_steps)
        if dx.size <= chunk:
            return self._window(gx, gy, dx, dy, start, stop, n_steps)
        parts = [
            self._window(
                _take(gx, slice(i, i + chunk)),
                _take(gy, slice(i, i + chunk)),
                dx[i : i + chunk],
                dy[i : i + chunk],
                start,
                stop,
                n_steps,
            )
            for i in range(0, dx.size, chunk)
        ]
        return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])

    def _window(
        self,
        gx: np.ndarray | float,
        gy: np.ndarray | float,
        dx: np.ndarray,
        dy: np.ndarray,
        start: float,
        stop: float,
        n_steps: int,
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


def _unit_error(rng: np.random.Generator, std: float) -> float:
    """One unit's systematic error: Gaussian with ``std``, truncated at the datasheet's
    bound (2 std): a unit outside its stated accuracy is out of specification."""
    if not std:
        return 0.0
    while True:
        value = float(rng.normal(0.0, std))
        if abs(value) <= 2.0 * std:
            return value


class Lidar:
    """Simulated 2D LiDAR on a robot at ``pose``; beam ``i`` points at ``yaw + i * inc``.

    ``scan`` returns float32 ranges, ``inf`` where there is no valid return (nothing
    within ``range_max``, closer than ``range_min``, or a dropout). With the ``ideal``
    setting that is the true range plus Gaussian noise, quantised; the ``standard``
    setting adds the error sources of :class:`LidarConfig` (the unit's systematic range
    error is drawn from ``rng`` when the LiDAR is made). The LiDAR sits at the robot's
    centre, in the plane ``height`` above the floor. Map walls have the diffuse
    reflectivity ``wall_reflectivity``; obstacles carry their own.
    """

    angle_min: float = 0.0

    def __init__(
        self,
        static: GridMap,
        obstacles: Sequence[Obstacle] = (),
        config: LidarConfig | None = None,
        rng: np.random.Generator | int | None = None,
        height: float = WAFFLE_PI.lidar_height,
        wall_reflectivity: float = 0.8,
    ):
        self.config = config or LidarConfig()
        self.height = float(height)
        if not 0.0 <= wall_reflectivity <= 1.0:
            raise ValueError(f"wall reflectivity must be in [0, 1], got {wall_reflectivity}")
        self.wall_reflectivity = float(wall_reflectivity)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.caster = GridCaster.from_map(static)
        self.angles = np.arange(self.config.beams) * self.config.angle_increment
        self._cos, self._sin = np.cos(self.angles), np.sin(self.angles)
        cfg = self.config
        # This unit's systematic error: an offset below near_range, a scale beyond it.
        self.bias_offset = _unit_error(self.rng, cfg.bias_std)
        self.bias_scale = _unit_error(self.rng, cfg.bias_frac_std)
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

    def bias(self, ranges: np.ndarray) -> np.ndarray:
        """This unit's systematic range error (metres) at each true range."""
        cfg = self.config
        return np.where(ranges < cfg.near_range, self.bias_offset, self.bias_scale * ranges)

    def beam_times(self) -> np.ndarray | None:
        """When each beam of a scan is taken, in seconds from the scan's stamp (``<= 0``),
        or None when a scan is taken at one instant (see :meth:`_beam_rays`). This is the
        scanner's timing, which the robot's own software knows."""
        cfg = self.config
        if not cfg.realistic or not cfg.sweep:
            return None
        return -(np.arange(cfg.beams) + 1.0) / cfg.beams * cfg.sweep / cfg.rate_hz

    def scan(self, pose: Pose, velocity: tuple[float, float] | None = None) -> np.ndarray:
        """One measured scan (float32) stamped at ``pose``, with limits applied.

        ``velocity`` ``(v, w)`` (m/s, rad/s) is the robot's twist while the scan was
        taken; with ``sweep > 0`` each beam is cast from where the robot was when the
        rotating head pointed that way, and reported in the frame of ``pose`` (as the
        driver does: one stamp per scan), so a scan taken while moving is distorted.
        """
        cfg = self.config
        if not cfg.realistic:
            ranges = self._cast_one(float(pose[0]), float(pose[1]), float(pose[2]))
            return self._measure(ranges)
        ox, oy, dx, dy = self._beam_rays(pose, velocity)
        ranges, signal = self._cast_detail(ox, oy, dx, dy)
        if cfg.footprint_deg > 0:
            ranges, signal = self._mixed_pixels(ox, oy, dx, dy, ranges, signal)
        finite = np.isfinite(ranges)
        keep = self.rng.random(ranges.shape) < cfg.return_probability(ranges, signal)
        ranges = np.where(finite, ranges + self.bias(np.where(finite, ranges, 0.0)), ranges)
        return self._measure(np.where(keep, ranges, np.inf))

    def _measure(self, ranges: np.ndarray) -> np.ndarray:
        """Add the range noise, quantise and apply the limits."""
        cfg = self.config
        if cfg.noise_std > 0 or cfg.noise_frac > 0:
            finite = np.where(np.isfinite(ranges), ranges, 0.0)
            ranges = ranges + self.rng.normal(0.0, 1.0, ranges.shape) * cfg.noise_sigma(finite)
        if cfg.range_resolution > 0:
            ranges = np.round(ranges / cfg.range_resolution) * cfg.range_resolution
        return self._limit(ranges)

    def _beam_rays(
        self, pose: Pose, velocity: tuple[float, float] | None
    ) -> tuple[np.ndarray | float, np.ndarray | float, np.ndarray, np.ndarray]:
        """Origins and directions of the beams of a scan stamped at ``pose``.

        The LDS-01 turns clockwise seen from above (its driver stores sample ``j`` of a
        revolution at beam ``359 - j``) and stamps the scan when the revolution is
        complete, so beam ``k`` was taken ``(k + 1) / beams`` of a period before the
        stamp. The pose then is found by running the constant twist backwards.
        """
        x, y, yaw = float(pose[0]), float(pose[1]), float(pose[2])
        cfg = self.config
        v, w = velocity if velocity is not None else (0.0, 0.0)
        if not cfg.sweep or (v == 0.0 and w == 0.0):
            c, s = math.cos(yaw), math.sin(yaw)
            return x, y, c * self._cos - s * self._sin, s * self._cos + c * self._sin
        tau = self.beam_times()
        assert tau is not None  # realistic, with a sweep
        bx, by, heading = hold_twist(x, y, yaw, v, w, tau)
        direction = heading + self.angles
        return bx, by, np.cos(direction), np.sin(direction)

    def _cast_detail(
        self, ox: np.ndarray | float, oy: np.ndarray | float, dx: np.ndarray, dy: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exact distance along each ray and the surface's ``reflectivity * cos(incidence)``
        there (the factor of the received signal that is not the range)."""
        rmax = self.config.range_max
        dist, y_face = self.caster.cast(ox, oy, None, rmax, directions=(dx, dy))
        signal = self.wall_reflectivity * np.where(y_face, np.abs(dy), np.abs(dx))
        near = self._obstacle_set.reachable(np.ravel(ox)[:1], np.ravel(oy)[:1], rmax + 1.0)
        if len(near):
            hit, index, cos_inc = near.hit(ox, oy, dx, dy)
            closer = hit < dist
            if closer.any():
                dist = np.where(closer, hit, dist)
                ob = np.maximum(index, 0)
                rho = near.reflectivity[ob]
                lobe = np.where(
                    near.shiny[ob],
                    _SHINY_DIFFUSE
                    + (1 - _SHINY_DIFFUSE) * cos_inc**_SHINY_LOBE / np.maximum(cos_inc, 1e-6),
                    1.0,
                )
                signal = np.where(closer, rho * cos_inc * lobe, signal)
        return dist, signal

    def _mixed_pixels(
        self,
        ox: np.ndarray | float,
        oy: np.ndarray | float,
        dx: np.ndarray,
        dy: np.ndarray,
        ranges: np.ndarray,
        signal: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Beams next to a range edge: if the two halves of the footprint land on
        different surfaces, the receiver sees both spots and reports the power-weighted
        mean of their ranges (a mixed pixel, between the two surfaces)."""
        r = np.where(np.isfinite(ranges), ranges, self.config.range_max * 2)
        jump = np.abs(np.diff(r, append=r[:1])) > _EDGE_GAP
        edge = np.flatnonzero(jump | np.roll(jump, 1))
        if not edge.size:
            return ranges, signal
        half = math.radians(self.config.footprint_deg) / 2
        # Both halves of every edge beam's footprint in one cast (a cast's fixed cost is
        # most of it for a few dozen rays): the first n rays are the -half ones.
        c = np.array([math.cos(-half), math.cos(half)])[:, None]
        s = np.array([math.sin(-half), math.sin(half)])[:, None]
        ex, ey = (dx[edge] * c - dy[edge] * s).ravel(), (dx[edge] * s + dy[edge] * c).ravel()
        if np.ndim(ox) == 0:
            o: tuple[np.ndarray | float, np.ndarray | float] = (ox, oy)
        else:
            o = (np.tile(np.ravel(ox)[edge], 2), np.tile(np.ravel(oy)[edge], 2))
        r2, s2 = self._cast_detail(*o, ex, ey)
        n = edge.size
        ra, rb, sa, sb = r2[:n], r2[n:], s2[:n], s2[n:]
        two = np.flatnonzero(np.isfinite(ra) & np.isfinite(rb))
        two = two[np.abs(ra[two] - rb[two]) > _EDGE_GAP]
        if not two.size:
            return ranges, signal
        ra, rb, sa, sb = ra[two], rb[two], sa[two], sb[two]
        pa, pb = sa / np.maximum(ra, 1e-6) ** 2, sb / np.maximum(rb, 1e-6) ** 2
        mixed = (ra * pa + rb * pb) / np.maximum(pa + pb, 1e-12)
        ranges, signal = ranges.copy(), signal.copy()
        ranges[edge[two]] = mixed
        # The stronger spot sets whether the receiver answers at all.
        signal[edge[two]] = np.maximum(sa, sb)
        return ranges, signal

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
