"""Obstacle outlines: shape fits to LiDAR points, and the grid outline after circling.

Only part of an object is ever seen from a robot driving past it, so the centroid of
what is seen is biased toward the robot. :func:`fit_shape` fits the object instead:

* a **circle** (geometric least squares, started from the algebraic Kasa fit) for round
  objects -- its centre is right even when only the front arc is seen;
* a **rectangle** whose orientation maximises the closeness criterion of search-based
  L-shape fitting (Zhang et al., 2017). Each point is assigned to a face that its sensor
  position could see; a face with enough points is *observed* and placed at the median of
  its points (robust to range noise). A side whose face was not observed is placed at the
  far end of the perpendicular faces when those were seen (an L-shape gives the whole box),
  else at an assumed depth behind the seen face (``depth_ratio`` x the face's length: a
  square prior) -- this shifts the centre away from the sensor by half the unseen depth;
* a **blob** (mean and convex hull of the points) when there are too few points.

:func:`refine_outline` is the original's outline step after circling an obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from eva_missions.gridmap import GridMap
from eva_missions.perception.occupancy import LogOddsGrid

Point = tuple[float, float]


@dataclass(frozen=True)
class ShapeParams:
    """Settings of :func:`fit_shape` (metres and radians)."""

    min_points: int = 8  # fewer points: a blob
    circle_min_radius: float = 0.02
    circle_max_radius: float = 0.35
    circle_min_span: float = math.radians(60.0)  # arc around the centre that the points cover
    circle_preference: float = 0.75  # circle wins when its RMS < this x the rectangle's
    face_min_fraction: float = 0.08  # share of the points a face needs to count as observed
    face_min_points: int = 4
    depth_ratio: float = 1.0  # unseen depth = this x the seen face's length
    depth_min: float = 0.05
    depth_max: float = 0.6
    angle_step_deg: float = 0.5  # resolution of the rectangle's orientation
    closeness_d0: float = 0.01  # m, floor of the closeness criterion's distances
    max_points: int = 3000  # more are thinned evenly (in the order given) before fitting
    # Splitting one group of points into a cylinder and another object that touch it
    # (:func:`split_circle`): RANSAC circles within this distance of their points, ...
    split_tolerance: float = 0.015
    split_smoothing: float = 0.04
    split_iterations: int = 300
    split_min_fraction: float = 0.15  # ... each part at least this share of the points
    split_gain: float = 0.6  # ... and the two fits' RMS below this x the single fit's


@dataclass(frozen=True)
class ShapeFit:
    """A fitted obstacle shape in map coordinates.

    ``width <= length`` are the extents (for a circle both are the diameter); ``angle``
    is the bearing of the length axis; ``rms`` the RMS distance of the points to the
    fitted boundary; ``faces`` how many rectangle faces had points (0 otherwise).
    """

    shape: str
    x: float
    y: float
    width: float
    length: float
    angle: float
    outline: list[Point]
    rms: float
    faces: int = 0


def fit_circle(points: np.ndarray) -> tuple[float, float, float, float] | None:
    """Least-squares circle ``(cx, cy, r, rms)`` through ``points`` (N x 2), or None.

    Kasa's algebraic fit starts a geometric fit with a soft-L1 loss (robust to a few
    stray points). None when there are fewer than 3 points or the fit is degenerate.
    """
    p = np.asarray(points, dtype=np.float64)
    if p.shape[0] < 3:
        return None
    mean = p.mean(axis=0)
    q = p - mean
    a = np.column_stack([2.0 * q, np.ones(len(q))])
    sol, *_ = np.linalg.lstsq(a, (q**2).sum(axis=1), rcond=None)
    r2 = sol[2] + sol[0] ** 2 + sol[1] ** 2
    if not np.isfinite(r2) or r2 <= 0.0:
        return None

    def residual(c: np.ndarray) -> np.ndarray:
        distance: np.ndarray = np.hypot(q[:, 0] - c[0], q[:, 1] - c[1]) - c[2]
        return distance

    from scipy.optimize import least_squares  # lazy: a slow import

    fit = least_squares(
        residual, np.array([sol[0], sol[1], math.sqrt(r2)]), loss="soft_l1", f_scale=0.01
    )
    cx, cy, r = fit.x
    if not np.all(np.isfinite(fit.x)) or r <= 0.0:
        return None
    rms = float(np.sqrt(np.mean(residual(fit.x) ** 2)))
    return float(cx + mean[0]), float(cy + mean[1]), float(r), rms


def _arc_span(points: np.ndarray, cx: float, cy: float) -> float:
    """Angle (rad) around ``(cx, cy)`` that the points cover: 2 pi minus the largest gap."""
    ang = np.sort(np.arctan2(points[:, 1] - cy, points[:, 0] - cx))
    gaps = np.diff(np.concatenate([ang, ang[:1] + 2.0 * math.pi]))
    return float(2.0 * math.pi - gaps.max())


def _closeness(q: np.ndarray, theta: np.ndarray, d0: float) -> np.ndarray:
    """Closeness criterion of the rectangle orientations ``theta`` for points ``q``."""
    c, s = np.cos(theta), np.sin(theta)
    edge_dist = []
    for coord in (q[:, :1] * c + q[:, 1:] * s, -q[:, :1] * s + q[:, 1:] * c):
        lo, hi = np.quantile(coord, [0.01, 0.99], axis=0)
        edge_dist.append(np.clip(np.minimum(coord - lo, hi - coord), 0.0, None))
    weight: np.ndarray = (1.0 / np.maximum(np.minimum(*edge_dist), d0)).sum(axis=0)
    return weight


def _best_orientation(q: np.ndarray, params: ShapeParams) -> float:
    """Rectangle orientation in [0, pi/2) that maximises the closeness criterion.

    Searched on at most 800 of the points, every 3 degrees, then refined around the best
    to ``angle_step_deg``.
    """
    q = q[:: max(1, len(q) // 800)]
    coarse = np.radians(np.arange(0.0, 90.0, 3.0))
    best = coarse[int(np.argmax(_closeness(q, coarse, params.closeness_d0)))]
    step = math.radians(params.angle_step_deg)
    fine = best + np.arange(-math.radians(3.0), math.radians(3.0) + 1e-9, step)
    theta = fine[int(np.argmax(_closeness(q, fine, params.closeness_d0)))]
    return float(theta % (math.pi / 2.0))


def _assign_faces(
    coords: np.ndarray, sensors: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Face index (0: -u, 1: +u, 2: -v, 3: +v) of each point, and its distance to it.

    A point can only lie on a face its sensor was in front of; among those, the nearest.
    """
    face_pos = np.array([lo[0], hi[0], lo[1], hi[1]])
    axis = np.array([0, 0, 1, 1])
    dist = np.abs(coords[:, axis] - face_pos)
    visible = np.column_stack(
        [sensors[:, 0] < lo[0], sensors[:, 0] > hi[0], sensors[:, 1] < lo[1], sensors[:, 1] > hi[1]]
    )
    visible[~visible.any(axis=1)] = True  # sensor inside the box: noise, allow any face
    dist = np.where(visible, dist, np.inf)
    face = np.argmin(dist, axis=1)
    return face, dist[np.arange(len(face)), face]


def _resolve_axis(
    k: int,
    coords: np.ndarray,
    face: np.ndarray,
    seen: np.ndarray,
    pos: np.ndarray,
    q_lo: np.ndarray,
    q_hi: np.ndarray,
    other_length: float,
    params: ShapeParams,
) -> tuple[float, float]:
    """Bounds ``(lo, hi)`` of the rectangle along axis ``k`` (0: u, 1: v).

    Both faces seen: their medians. Neither: the points' extent. One: the box extends
    from it away from the sensors, as deep as the perpendicular faces' points reach, or
    by the prior depth when those were not seen.
    """
    neg, pos_face = 2 * k, 2 * k + 1
    if seen[neg] and seen[pos_face]:
        return float(pos[neg]), float(pos[pos_face])
    if not seen[neg] and not seen[pos_face]:
        return float(q_lo[k]), float(q_hi[k])
    perpendicular = [f for f in (2 * (1 - k), 2 * (1 - k) + 1) if seen[f]]
    side_pts = coords[np.isin(face, perpendicular), k]
    near, sign, quant = (pos[neg], 1.0, 0.99) if seen[neg] else (pos[pos_face], -1.0, 0.01)
    depth = sign * (float(np.quantile(side_pts, quant)) - near) if side_pts.size else math.nan
    if not math.isfinite(depth) or depth < params.depth_min:
        prior = params.depth_ratio * other_length
        depth = float(np.clip(prior, params.depth_min, params.depth_max))
    far = near + sign * depth
    return (float(min(near, far)), float(max(near, far)))


def fit_rectangle(
    points: np.ndarray, sensors: np.ndarray, params: ShapeParams | None = None
) -> ShapeFit:
    """Rectangle fitted to ``points`` seen from ``sensors`` (both N x 2, map coords)."""
    params = params or ShapeParams()
    p = np.asarray(points, dtype=np.float64)
    s = np.asarray(sensors, dtype=np.float64)
    mean = p.mean(axis=0)
    q = p - mean
    theta = _best_orientation(q, params)
    axes = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
    coords, scoords = q @ axes.T, (s - mean) @ axes.T
    q_lo, q_hi = np.quantile(coords, [0.01, 0.99], axis=0)
    face, dist = _assign_faces(coords, scoords, q_lo, q_hi)
    counts = np.bincount(face, minlength=4)
    seen = counts >= max(params.face_min_points, params.face_min_fraction * len(p))
    pos = np.array(
        [np.median(coords[face == f, f // 2]) if counts[f] else math.nan for f in range(4)]
    )
    # u first, with v's raw extent as the prior's face length (right when v has no seen
    # face, i.e. u's face is the only one); then v with u's resolved length.
    u = _resolve_axis(0, coords, face, seen, pos, q_lo, q_hi, float(q_hi[1] - q_lo[1]), params)
    v = _resolve_axis(1, coords, face, seen, pos, q_lo, q_hi, u[1] - u[0], params)
    cu, cv = (u[0] + u[1]) / 2.0, (v[0] + v[1]) / 2.0
    centre = mean + cu * axes[0] + cv * axes[1]
    lu, lv = u[1] - u[0], v[1] - v[0]
    corners = [
        centre + a * axes[0] * lu / 2.0 + b * axes[1] * lv / 2.0
        for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    seen_pos = np.where(seen[face], pos[face], np.nan)
    resid = np.abs(coords[np.arange(len(face)), face // 2] - seen_pos)
    resid = np.where(np.isfinite(resid), resid, dist)
    angle = theta if lu >= lv else theta + math.pi / 2.0
    return ShapeFit(
        shape="rectangle",
        x=float(centre[0]),
        y=float(centre[1]),
        width=float(min(lu, lv)),
        length=float(max(lu, lv)),
        angle=float(math.remainder(angle, math.pi)),
        outline=[(float(c[0]), float(c[1])) for c in corners],
        rms=float(np.sqrt(np.mean(resid**2))),
        faces=int(seen.sum()),
    )


def _blob(points: np.ndarray) -> ShapeFit:
    p = np.asarray(points, dtype=np.float64)
    cx, cy = p.mean(axis=0)
    if len(p) >= 3:
        hull = cv2.convexHull(p.astype(np.float32)).reshape(-1, 2)
        (_, _), (w, h), ang = cv2.minAreaRect(p.astype(np.float32))
    else:
        hull, w, h, ang = p, float(np.ptp(p[:, 0])), float(np.ptp(p[:, 1])), 0.0
    return ShapeFit(
        shape="blob",
        x=float(cx),
        y=float(cy),
        width=float(min(w, h)),
        length=float(max(w, h)),
        angle=math.radians(float(ang)),
        outline=[(float(a), float(b)) for a, b in hull],
        rms=0.0,
    )


def _circle_outline(cx: float, cy: float, r: float, n: int = 16) -> list[Point]:
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    return [(float(cx + r * math.cos(t)), float(cy + r * math.sin(t))) for t in a]


def circle_shape(points: np.ndarray) -> ShapeFit | None:
    """The least-squares circle of ``points`` as a :class:`ShapeFit`, or None."""
    circ = fit_circle(points)
    if circ is None:
        return None
    cx, cy, r, rms = circ
    return ShapeFit("circle", cx, cy, 2.0 * r, 2.0 * r, 0.0, _circle_outline(cx, cy, r), rms)


def fit_shape(
    points: np.ndarray, sensors: np.ndarray, params: ShapeParams | None = None
) -> ShapeFit:
    """Best of circle and rectangle for points seen from ``sensors`` (see module doc).

    The circle wins only if its radius is plausible, its points cover enough of an arc,
    its centre lies behind the points (seen from the sensors) and it fits clearly better.
    """
    params = params or ShapeParams()
    p = np.asarray(points, dtype=np.float64)
    s = np.asarray(sensors, dtype=np.float64)
    if len(p) > params.max_points:
        keep = np.linspace(0, len(p) - 1, params.max_points).astype(np.int64)
        p, s = p[keep], s[keep]
    if len(p) < params.min_points:
        return _blob(p)
    rect = fit_rectangle(p, s, params)
    circ = fit_circle(p)
    if circ is not None:
        cx, cy, r, rms = circ
        behind = np.dot(np.array([cx, cy]) - p.mean(axis=0), p.mean(axis=0) - s.mean(axis=0)) > 0
        if (
            params.circle_min_radius <= r <= params.circle_max_radius
            and behind
            and _arc_span(p, cx, cy) >= params.circle_min_span
            and rms < params.circle_preference * rect.rms
        ):
            return ShapeFit(
                shape="circle",
                x=cx,
                y=cy,
                width=2.0 * r,
                length=2.0 * r,
                angle=0.0,
                outline=_circle_outline(cx, cy, r),
                rms=rms,
            )
    return rect


def _circles_through(p: np.ndarray, triples: np.ndarray) -> tuple[np.ndarray, ...]:
    """Centres and radii of the circles through each row of point ``triples`` (K x 3)."""
    a, b, c = p[triples[:, 0]], p[triples[:, 1]], p[triples[:, 2]]
    d = 2.0 * (
        a[:, 0] * (b[:, 1] - c[:, 1])
        + b[:, 0] * (c[:, 1] - a[:, 1])
        + c[:, 0] * (a[:, 1] - b[:, 1])
    )
    ok = np.abs(d) > 1e-12
    d = np.where(ok, d, 1.0)
    na, nb, nc = (a**2).sum(1), (b**2).sum(1), (c**2).sum(1)
    ux = (na * (b[:, 1] - c[:, 1]) + nb * (c[:, 1] - a[:, 1]) + nc * (a[:, 1] - b[:, 1])) / d
    uy = (na * (c[:, 0] - b[:, 0]) + nb * (a[:, 0] - c[:, 0]) + nc * (b[:, 0] - a[:, 0])) / d
    r = np.hypot(a[:, 0] - ux, a[:, 1] - uy)
    return ux, uy, np.where(ok, r, np.inf)


def _smoothed(points: np.ndarray, radius: float, iterations: int) -> np.ndarray:
    """Points moved to the mean of their neighbours within ``radius`` (mean shift):
    range noise of centimetres spreads a surface's points into a band that this draws
    back toward its middle."""
    from scipy.spatial import cKDTree  # lazy: a slow import

    q = np.asarray(points, dtype=np.float64)
    for _ in range(iterations):
        tree = cKDTree(q)
        pairs = tree.query_pairs(radius, output_type="ndarray")
        total, count = q.copy(), np.ones(len(q))
        for a, b in ((pairs[:, 0], pairs[:, 1]), (pairs[:, 1], pairs[:, 0])):
            np.add.at(total, a, q[b])
            np.add.at(count, a, 1.0)
        q = total / count[:, None]
    return q


def split_circle(
    points: np.ndarray, sensors: np.ndarray, params: ShapeParams | None = None
) -> np.ndarray | None:
    """Bool mask of the points of a cylinder that touches another object, or None.

    Two objects closer than the LiDAR can see between (a cylinder 5 mm from a box) give
    one group of points. On the points smoothed by mean shift (``split_smoothing`` m,
    twice), RANSAC (fixed seed: repeatable) looks for the circle of plausible radius
    that most points lie within ``split_tolerance`` of, less three times the points
    inside it (a LiDAR never sees inside a solid cylinder). The group is split when the
    circle's points and the rest each hold ``split_min_fraction`` of the points, the
    circle is a fit on its own (arc span, centre behind the points seen from the
    sensors), the rest lies outside it, and the two fits together leave an RMS below
    ``split_gain`` x the best single fit's (one box fits its own points well, so it is
    never split).
    """
    params = params or ShapeParams()
    raw = np.asarray(points, dtype=np.float64)
    stride = max(1, int(math.ceil(len(raw) / params.max_points)))
    p = raw[::stride]
    s = np.asarray(sensors, dtype=np.float64)[::stride]
    n, need = len(p), max(params.min_points, int(math.ceil(params.split_min_fraction * len(p))))
    if n < 2 * need:
        return None
    q = _smoothed(p, params.split_smoothing, 2)
    single = fit_shape(q, s, params)
    best: tuple[float, np.ndarray] | None = None
    for circle in _ransac_circles(q, params):
        split = _try_split(q, s, circle, need, single.rms, params)
        if split is not None and (best is None or split[0] < best[0]):
            best = split
    if best is None:
        return None
    # Every point, thinned or not, goes with its smoothed neighbour's side.
    from scipy.spatial import cKDTree  # lazy: a slow import

    nearest = cKDTree(p).query(raw)[1]
    sides: np.ndarray = best[1][nearest]
    return sides


def _try_split(
    q: np.ndarray,
    s: np.ndarray,
    circle: tuple[float, float, float],
    need: int,
    single_rms: float,
    params: ShapeParams,
) -> tuple[float, np.ndarray] | None:
    """``(two fits' RMS / the single fit's, circle mask)`` if ``circle`` passes every test
    of :func:`split_circle`, else None."""
    tol = params.split_tolerance
    near = np.abs(np.hypot(q[:, 0] - circle[0], q[:, 1] - circle[1]) - circle[2]) <= tol
    fit = fit_circle(q[near])
    if fit is None:
        return None
    cx, cy, radius, rms_c = fit
    ring = np.hypot(q[:, 0] - cx, q[:, 1] - cy) - radius
    on_circle = np.abs(ring) <= tol
    rest = ~on_circle
    if on_circle.sum() < need or rest.sum() < need:
        return None
    if not params.circle_min_radius <= radius <= params.circle_max_radius:
        return None
    centroid = q[on_circle].mean(axis=0)
    behind = np.dot(np.array([cx, cy]) - centroid, centroid - s[on_circle].mean(axis=0)) > 0
    if not behind or _arc_span(q[on_circle], cx, cy) < params.circle_min_span:
        return None
    if np.mean(ring[rest] > tol) < 0.9:  # the rest lies outside the circle
        return None
    other = fit_shape(q[rest], s[rest], params)
    if other.shape == "blob" or math.hypot(other.x - cx, other.y - cy) < radius:
        return None
    # Two solid objects do not overlap: the circle's centre lies outside the other's
    # outline by most of its radius (a rounded corner of one box fails this).
    outline = np.asarray(other.outline, dtype=np.float32).reshape(-1, 1, 2)
    outside = -cv2.pointPolygonTest(outline, (float(cx), float(cy)), True)
    if outside < 0.5 * radius:
        return None
    two = math.sqrt((on_circle.sum() * rms_c**2 + rest.sum() * other.rms**2) / len(q))
    ratio = two / max(single_rms, 1e-9)
    return (ratio, on_circle) if ratio < params.split_gain else None


def _ransac_circles(q: np.ndarray, params: ShapeParams) -> list[tuple[float, float, float]]:
    """The best-scoring distinct circles of :func:`split_circle`'s RANSAC (up to 8)."""
    n, tol = len(q), params.split_tolerance
    rng = np.random.default_rng(0)
    triples = np.array([rng.choice(n, 3, replace=False) for _ in range(params.split_iterations)])
    ux, uy, r = _circles_through(q, triples)
    plausible = (r >= max(params.circle_min_radius, 0.03)) & (r <= params.circle_max_radius)
    ux, uy, r = ux[plausible], uy[plausible], r[plausible]
    signed = np.hypot(q[None, :, 0] - ux[:, None], q[None, :, 1] - uy[:, None]) - r[:, None]
    score = (np.abs(signed) <= tol).sum(axis=1) - 3 * (signed < -tol).sum(axis=1)
    chosen: list[tuple[float, float, float]] = []
    for k in np.argsort(-score, kind="stable"):
        if len(chosen) == 8 or score[k] <= 0:
            break
        if all(math.hypot(ux[k] - a, uy[k] - b) > 0.02 for a, b, _ in chosen):
            chosen.append((float(ux[k]), float(uy[k]), float(r[k])))
    return chosen


def refine_outline(
    grid: LogOddsGrid | np.ndarray,
    like: GridMap,
    center_xy: tuple[float, float],
    side: float = 0.6,
    close_size: int = 7,
    epsilon_cells: float = 1.0,
    exclude_static: bool = True,
) -> list[Point]:
    """Outline polygon (map coordinates) of the obstacle around ``center_xy``.

    The original's step after circling an obstacle: take the square of side ``side``
    (R, 0.6 m) centred on the obstacle from the new grid (a :class:`LogOddsGrid`, or a
    bool occupied array shaped like ``like.grid``), close it with a
    ``close_size`` x ``close_size`` ellipse, keep the largest external contour and
    simplify it with Ramer-Douglas-Peucker (``epsilon_cells`` cells). With
    ``exclude_static`` the cells occupied in the original map ``like`` are dropped first,
    so that a wall inside the square does not become the outline. Vertices are centres
    of boundary cells (up to half a cell inside the true edge). Empty list when the
    square holds no occupied cell.
    """
    occ = grid.occupied() if isinstance(grid, LogOddsGrid) else np.asarray(grid, dtype=bool)
    if occ.shape != like.grid.shape:
        raise ValueError(f"grid shape {occ.shape} differs from the map's {like.grid.shape}")
    if exclude_static:
        occ = occ & ~like.occupied
    half = side / 2.0
    lo_x, lo_y = like.world_to_cell(center_xy[0] - half, center_xy[1] - half)
    hi_x, hi_y = like.world_to_cell(center_xy[0] + half, center_xy[1] + half)
    ix0, iy0 = max(int(lo_x), 0), max(int(lo_y), 0)
    ix1, iy1 = min(int(hi_x), like.width - 1), min(int(hi_y), like.height - 1)
    if ix1 < ix0 or iy1 < iy0:
        return []
    patch = occ[iy0 : iy1 + 1, ix0 : ix1 + 1].astype(np.uint8) * 255
    if not patch.any():
        return []
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (close_size, close_size))
    # Pad with empty cells: OpenCV's erosion takes the outside of the image as occupied,
    # which would glue anything the dilation brought to the square's edge onto it.
    pad = close_size
    padded = cv2.copyMakeBorder(patch, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=0)
    closed = cv2.morphologyEx(padded, cv2.MORPH_CLOSE, kernel)[pad:-pad, pad:-pad]
    contours, _ = cv2.findContours(
        np.ascontiguousarray(closed), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE
    )
    largest = max(contours, key=lambda c: (cv2.contourArea(c), len(c)))
    poly = cv2.approxPolyDP(largest, epsilon_cells, True).reshape(-1, 2)
    xs, ys = like.cell_to_world(poly[:, 0] + ix0, poly[:, 1] + iy0)
    return [(float(x), float(y)) for x, y in zip(xs, ys, strict=True)]
