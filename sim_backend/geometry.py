"""World obstacles (boxes and cylinders), exact ray intersection, and the solid-world raster.

Obstacles are objects the world file places on top of the static map: parts that fell
down, tools left behind, posts. They are kept as exact shapes so that sensors can hit
them analytically (a 0.02 m chair leg is not lost in 0.05 m cells); :func:`rasterise`
turns them into grid cells for whatever needs a grid (collision checks, costmaps).

Frames: map coordinates in metres, yaw in radians counter-clockwise from +x.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt

from eva_missions.gridmap import FREE, GridMap

SHAPES = ("box", "cylinder")
# Surface finishes the LiDAR model knows: "matte" reflects diffusely (Lambert), "shiny"
# mostly specularly (painted metal, plastic film): it answers only near the normal.
MATERIALS = ("matte", "shiny")
Arr = np.ndarray | float  # arguments that broadcast

# Added to ray directions in the slab test, so that an exactly parallel ray never
# divides by 0; far below any real direction component, so it changes nothing else.
_TINY = 1e-200


@dataclass(frozen=True)
class Obstacle:
    """A world obstacle standing on the floor, from 0 up to ``height`` metres.

    ``shape`` is ``"box"`` (``size`` = length along its local x, width along local y,
    rotated by ``yaw`` about ``center``) or ``"cylinder"`` (``radius`` about ``center``).
    ``color`` is the RGB colour the camera renders it in. ``reflectivity`` (0..1) is the
    diffuse reflectance at the LiDAR's near-infrared wavelength and ``material`` its
    finish (one of ``MATERIALS``). Invalid values raise ``ValueError`` naming the field.
    """

    shape: str
    center: tuple[float, float]
    size: tuple[float, float] = (0.0, 0.0)
    yaw: float = 0.0
    radius: float = 0.0
    height: float = 0.5
    color: tuple[int, int, int] = (200, 200, 200)
    reflectivity: float = 0.5
    material: str = "matte"

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"obstacle shape must be one of {SHAPES}, got {self.shape!r}")
        # Normalise sequences (e.g. lists from YAML) to tuples so the object stays hashable.
        object.__setattr__(self, "center", _pair("center", self.center))
        object.__setattr__(self, "size", _pair("size", self.size))
        object.__setattr__(self, "color", _colour(self.color))
        if self.material not in MATERIALS:
            raise ValueError(f"obstacle material must be one of {MATERIALS}, got {self.material!r}")
        for name in ("yaw", "radius", "height", "reflectivity"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"obstacle {name} must be a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"obstacle {name} must be finite, got {value!r}")
        if self.height <= 0:
            raise ValueError(f"obstacle height must be > 0 m, got {self.height}")
        if not 0.0 <= self.reflectivity <= 1.0:
            raise ValueError(f"obstacle reflectivity must be in [0, 1], got {self.reflectivity}")
        if self.shape == "box" and min(self.size) <= 0:
            raise ValueError(f"box size must be two lengths > 0 m, got {self.size}")
        if self.shape == "cylinder" and self.radius <= 0:
            raise ValueError(f"cylinder radius must be > 0 m, got {self.radius}")

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Boolean array: which map points ``(x, y)`` lie inside the shape (boundary included)."""
        dx = np.asarray(x, dtype=float) - self.center[0]
        dy = np.asarray(y, dtype=float) - self.center[1]
        if self.shape == "cylinder":
            return dx * dx + dy * dy <= self.radius**2
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        return (np.abs(lx) <= self.size[0] / 2) & (np.abs(ly) <= self.size[1] / 2)

    def bounding_radius(self) -> float:
        """Radius of the smallest circle about ``center`` that holds the whole shape."""
        if self.shape == "cylinder":
            return float(self.radius)
        return math.hypot(*self.size) / 2

    def corners(self) -> np.ndarray:
        """A box's four corners in map coordinates, shape (4, 2), counter-clockwise."""
        if self.shape != "box":
            raise ValueError("only a box has corners")
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return local @ np.array([[c, s], [-s, c]]) + np.asarray(self.center)


def _pair(name: str, value: Sequence[float]) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"obstacle {name} must be two numbers, got {value!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"obstacle {name} must be finite, got {value!r}")
    return (a, b)


def _colour(value: Sequence[int]) -> tuple[int, int, int]:
    try:
        rgb = tuple(int(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"obstacle color must be three integers 0..255, got {value!r}") from None
    if len(rgb) != 3 or not all(0 <= v <= 255 for v in rgb):
        raise ValueError(f"obstacle color must be three integers 0..255, got {value!r}")
    return (rgb[0], rgb[1], rgb[2])


# --------------------------------------------------------------------------- rays


def ray_box(
    ox: np.ndarray,
    oy: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    cx: np.ndarray,
    cy: np.ndarray,
    yaw: np.ndarray,
    hx: np.ndarray,
    hy: np.ndarray,
) -> np.ndarray:
    """Distance along unit rays ``o + t d`` to rotated boxes (slab method), all broadcast.

    Returns ``t >= 0`` of the first hit, ``0`` for a ray starting inside a box and
    ``inf`` for a miss. Boxes are given by centre, yaw and half sizes ``hx, hy``.
    """
    return _ray_box(ox, oy, dx, dy, cx, cy, np.cos(yaw), np.sin(yaw), hx, hy)


def _ray_box(
    ox: Arr, oy: Arr, dx: Arr, dy: Arr, cx: Arr, cy: Arr, c: Arr, s: Arr, hx: Arr, hy: Arr
) -> np.ndarray:
    """:func:`ray_box` with the boxes' yaw given as cosine and sine."""
    px, py = ox - cx, oy - cy
    # Ray origin and direction in each box's own frame.
    lox, loy = c * px + s * py, c * py - s * px
    near_x, far_x = _slab(lox, dx * c + dy * s, hx)
    near_y, far_y = _slab(loy, dy * c - dx * s, hy)
    # Clamping the entry at 0 folds "exit behind the origin" into "entry after exit".
    t_near = np.maximum(np.maximum(near_x, near_y), 0.0)
    return np.where(t_near <= np.minimum(far_x, far_y), t_near, np.inf)


def _slab(origin: Arr, direction: Arr, half: Arr) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit ``t`` of rays through the slab ``|u| <= half`` along one axis."""
    # A direction exactly 0 (parallel to the slab) becomes 1e-200: no 0 / 0, and the
    # slab then spans all t inside it and none outside, as it should.
    direction = direction + _TINY
    t1, t2 = (-half - origin) / direction, (half - origin) / direction
    return np.minimum(t1, t2), np.maximum(t1, t2)


def ray_circle(ox: Arr, oy: Arr, dx: Arr, dy: Arr, cx: Arr, cy: Arr, r: Arr) -> np.ndarray:
    """Distance along unit rays ``o + t d`` to circles, all broadcast.

    Returns ``t >= 0`` of the first hit, ``0`` for a ray starting inside a circle and
    ``inf`` for a miss.
    """
    px, py = ox - cx, oy - cy
    b = px * dx + py * dy
    disc = b * b - (px * px + py * py - r * r)
    with np.errstate(invalid="ignore"):
        root = np.sqrt(disc)  # NaN for rays that miss: every comparison below is False
    t_in = np.maximum(-b - root, 0.0)
    return np.where(t_in <= root - b, t_in, np.inf)


class ObstacleSet:
    """Obstacles packed into arrays for fast exact ray casting against all of them.

    Boxes and cylinders are each intersected in one broadcast pass, so the cost is a
    few dozen array operations whatever their number.
    """

    def __init__(self, obstacles: Sequence[Obstacle]):
        self.obstacles = list(obstacles)
        self.boxes = [i for i, ob in enumerate(self.obstacles) if ob.shape == "box"]
        self.cylinders = [i for i, ob in enumerate(self.obstacles) if ob.shape == "cylinder"]
        # Parameters as (M, 1) columns, to broadcast against (1, R) rows of rays.
        b = (
            np.array(
                [
                    (*self.obstacles[i].center, self.obstacles[i].yaw, *self.obstacles[i].size)
                    for i in self.boxes
                ]
            )
            .reshape(-1, 5)
            .T[:, :, None]
        )
        self._box = (b[0], b[1], np.cos(b[2]), np.sin(b[2]), b[3] / 2, b[4] / 2)
        c = (
            np.array(
                [(*self.obstacles[i].center, self.obstacles[i].radius) for i in self.cylinders]
            )
            .reshape(-1, 3)
            .T[:, :, None]
        )
        self._cyl = (c[0], c[1], c[2])
        self.centers = np.array([ob.center for ob in self.obstacles]).reshape(-1, 2)
        self.bounds = np.array([ob.bounding_radius() for ob in self.obstacles])
        self._subsets: dict[bytes, ObstacleSet] = {}
        self._centre_list = [ob.center for ob in self.obstacles]
        self._bound_list = self.bounds.tolist()
        self.reflectivity = np.array([ob.reflectivity for ob in self.obstacles])
        self.shiny = np.array([ob.material == "shiny" for ob in self.obstacles], dtype=bool)
        # Per obstacle, for the incidence of hits (indexed by obstacle, not by ray).
        self._yaw = np.array([ob.yaw for ob in self.obstacles], dtype=float)
        self._is_box = np.array([ob.shape == "box" for ob in self.obstacles], dtype=bool)
        self._half = np.array([ob.size for ob in self.obstacles], dtype=float).reshape(-1, 2) / 2

    def __len__(self) -> int:
        return len(self.obstacles)

    def distances(
        self, ox: np.ndarray | float, oy: np.ndarray | float, angles: np.ndarray
    ) -> np.ndarray:
        """``(R, M)`` exact distances from ray origins along ``angles`` to each obstacle
        (``inf`` = miss, ``0`` = origin inside). ``ox, oy`` are scalars (one origin for
        all rays, the cheap case) or arrays broadcasting with ``angles``."""
        angles = np.ravel(angles)
        ox, oy, dx, dy = self._rays(ox, oy, np.cos(angles), np.sin(angles))
        out = np.empty((len(self), dx.size))
        if self.boxes:
            out[self.boxes] = _ray_box(ox, oy, dx, dy, *self._box)
        if self.cylinders:
            out[self.cylinders] = ray_circle(ox, oy, dx, dy, *self._cyl)
        return out.T

    def nearest(
        self, ox: np.ndarray | float, oy: np.ndarray | float, dx: np.ndarray, dy: np.ndarray
    ) -> np.ndarray:
        """Distance to the nearest obstacle along each ray (``inf`` if none), for rays
        with unit directions ``(dx, dy)`` (1-D arrays) from ``(ox, oy)`` (scalars for one
        shared origin, the cheap case, or 1-D arrays)."""
        ox, oy, dx, dy = self._rays(ox, oy, dx, dy)
        best = None
        if self.boxes:
            best = _ray_box(ox, oy, dx, dy, *self._box).min(axis=0)
        if self.cylinders:
            cyl = ray_circle(ox, oy, dx, dy, *self._cyl).min(axis=0)
            best = cyl if best is None else np.minimum(best, cyl)
        return np.full(dx.size, np.inf) if best is None else best

    def hit(
        self, ox: np.ndarray | float, oy: np.ndarray | float, dx: np.ndarray, dy: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Like :meth:`nearest`, and also which obstacle each ray hit (index into
        ``obstacles``, -1 for none) and the cosine of its incidence on that surface
        (angle between the ray and the surface normal; 1 = head-on)."""
        n = np.size(dx)
        rays = self._rays(ox, oy, dx, dy)
        parts, order = [], []
        if self.boxes:
            parts.append(_ray_box(*rays, *self._box))
            order += self.boxes
        if self.cylinders:
            parts.append(ray_circle(*rays, *self._cyl))
            order += self.cylinders
        if not parts:
            return np.full(n, np.inf), np.full(n, -1), np.ones(n)
        stacked = np.concatenate(parts) if len(parts) > 1 else parts[0]
        row = stacked.argmin(axis=0)
        dist = stacked[row, np.arange(n)]
        index = np.where(np.isfinite(dist), np.asarray(order)[row], -1)
        cos_inc = np.ones(n)
        hits = np.flatnonzero(index >= 0)
        if hits.size:
            ox_h = ox if np.ndim(ox) == 0 else np.ravel(ox)[hits]
            oy_h = oy if np.ndim(oy) == 0 else np.ravel(oy)[hits]
            cos_inc[hits] = self._incidence(
                index[hits], ox_h, oy_h, np.ravel(dx)[hits], np.ravel(dy)[hits], dist[hits]
            )
        return dist, index, cos_inc

    def _incidence(
        self,
        index: np.ndarray,
        ox: Arr,
        oy: Arr,
        dx: np.ndarray,
        dy: np.ndarray,
        dist: np.ndarray,
    ) -> np.ndarray:
        """|cos| of the angle between each ray and the normal where it hit obstacle
        ``index``: radial for a cylinder, the face's for a box (the face whose slab the
        hit point is nearest the edge of)."""
        hx, hy = ox + dist * dx, oy + dist * dy
        cx, cy = self.centers[index, 0], self.centers[index, 1]
        yaw, is_box = self._yaw[index], self._is_box[index]
        px, py = hx - cx, hy - cy
        c, s = np.cos(yaw), np.sin(yaw)
        lx, ly = c * px + s * py, -s * px + c * py
        half_x, half_y = self._half[index, 0], self._half[index, 1]
        x_face = (half_x - np.abs(lx)) <= (half_y - np.abs(ly))
        # Box normal in map coordinates: the box's local x or y axis.
        bnx, bny = np.where(x_face, c, -s), np.where(x_face, s, c)
        norm = np.maximum(np.hypot(px, py), 1e-12)
        nx, ny = np.where(is_box, bnx, px / norm), np.where(is_box, bny, py / norm)
        return np.clip(np.abs(nx * dx + ny * dy), 0.0, 1.0)

    @staticmethod
    def _rays(
        ox: Arr, oy: Arr, dx: np.ndarray, dy: np.ndarray
    ) -> tuple[Arr, Arr, np.ndarray, np.ndarray]:
        """Rays as ``(1, R)`` rows against ``(M, 1)`` obstacle columns: numpy's inner
        loops then run along the long ray axis, not the short obstacle one."""
        ox, oy = (np.ravel(v)[None, :] if np.ndim(v) else float(v) for v in (ox, oy))
        return ox, oy, np.ravel(dx)[None, :], np.ravel(dy)[None, :]

    def reachable(self, x: Arr, y: Arr, reach: float) -> ObstacleSet:
        """The obstacles that some point ``(x[i], y[i])`` has within ``reach`` (subsets
        are cached, so asking again from nearby is cheap)."""
        if not self.obstacles:
            return self
        if np.size(x) == 1 and len(self) <= 32:  # one point, few obstacles: plain Python
            px, py = float(np.ravel(x)[0]), float(np.ravel(y)[0])
            keep = np.array(
                [
                    math.hypot(px - cx, py - cy) - b <= reach
                    for (cx, cy), b in zip(self._centre_list, self._bound_list, strict=True)
                ]
            )
        else:
            gap = (
                np.hypot(
                    np.ravel(x)[:, None] - self.centers[:, 0],
                    np.ravel(y)[:, None] - self.centers[:, 1],
                )
                - self.bounds
            )
            keep = (gap <= reach).any(axis=0)
        return self._subset(keep)

    def _subset(self, keep: np.ndarray) -> ObstacleSet:
        """The obstacles flagged in ``keep``, cached: scans from nearby poses reuse them."""
        key = keep.tobytes()
        if key not in self._subsets:
            if len(self._subsets) > 256:
                self._subsets.clear()
            chosen = [ob for ob, k in zip(self.obstacles, keep, strict=True) if k]
            self._subsets[key] = self if keep.all() else ObstacleSet(chosen)
        return self._subsets[key]


def ray_obstacles(
    ox: np.ndarray, oy: np.ndarray, angles: np.ndarray, obstacles: Sequence[Obstacle]
) -> np.ndarray:
    """Exact distances from ray origins along ``angles`` to every obstacle.

    ``ox, oy, angles`` broadcast to ``R`` rays; returns an ``(R, len(obstacles))`` array
    (``inf`` = miss, ``0`` = origin inside).
    """
    bx, by, angles = np.broadcast_arrays(ox, oy, angles)
    if bx.size and np.all(bx == bx.flat[0]) and np.all(by == by.flat[0]):
        # one origin: the cheap case
        return ObstacleSet(obstacles).distances(float(bx.flat[0]), float(by.flat[0]), angles)
    return ObstacleSet(obstacles).distances(bx, by, angles)


# --------------------------------------------------------------------------- raster

# cv2 drawing takes fixed-point pixel coordinates with this many fractional bits.
_SHIFT = 8


def rasterise(
    static: GridMap, obstacles: Sequence[Obstacle], min_height: float = 0.0
) -> np.ndarray:
    """Boolean solid mask ``[iy, ix]`` of the world: map cells that are not FREE
    (OCCUPIED and UNKNOWN) plus every cell overlapped by an obstacle taller than
    ``min_height``.

    A cell counts as overlapped when its centre is inside the shape or the shape's
    outline passes through it, so thin objects (a 0.02 m post) still mark a cell.
    Use ``min_height=WAFFLE_PI.lidar_height`` for what the LiDAR can see.
    """
    solid = static.grid != FREE
    canvas = np.zeros(solid.shape, dtype=np.uint8)
    for ob in obstacles:
        if ob.height > min_height:
            _draw(canvas, static, ob)
    return solid | (canvas > 0)


def _draw(canvas: np.ndarray, static: GridMap, ob: Obstacle) -> None:
    """Draw one obstacle into ``canvas`` (rows = iy): filled area plus its outline."""
    scale = (1 << _SHIFT) / static.resolution

    def to_px(x: npt.ArrayLike, y: npt.ArrayLike) -> np.ndarray:
        # cv2 pixel (i, j) has its centre at integer coordinates: shift by half a cell.
        px = (np.asarray(x) - static.origin[0]) * scale - (1 << (_SHIFT - 1))
        py = (np.asarray(y) - static.origin[1]) * scale - (1 << (_SHIFT - 1))
        return np.round(np.stack([px, py], axis=-1)).astype(np.int32)

    if ob.shape == "box":
        pts = [to_px(*ob.corners().T).reshape(-1, 2)]  # one polygon
        cv2.fillPoly(canvas, pts, 1, lineType=cv2.LINE_8, shift=_SHIFT)
        cv2.polylines(canvas, pts, True, 1, thickness=1, lineType=cv2.LINE_4, shift=_SHIFT)
    else:
        centre = tuple(int(v) for v in to_px(*ob.center))
        radius = int(round(ob.radius * scale))
        cv2.circle(canvas, centre, radius, 1, thickness=-1, lineType=cv2.LINE_8, shift=_SHIFT)
        cv2.circle(canvas, centre, radius, 1, thickness=1, lineType=cv2.LINE_4, shift=_SHIFT)
        # A circle smaller than a cell may draw nothing: always mark the cell holding it.
        ix, iy = static.world_to_cell(*ob.center)
        if static.in_bounds(ix, iy):
            canvas[iy, ix] = 1
