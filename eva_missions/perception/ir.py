"""IR camera leak detection: cold (blue) region in an image, its bearing, and the leak's
map position triangulated from several views.

Expanding gas cools, so a leak shows as a cold region; the simulator (like the original
work) draws it blue in the RGB image. Detection follows the system brief: HSV threshold
(OpenCV hue 0..179) H in [100, 140], S and V in [50, 255], keep the largest connected
region of at least ``min_area`` pixels, centroid from its image moments
(``M10 / M00``, ``M01 / M00``).

Bearings use a pinhole camera: ``f = (W / 2) / tan(hfov / 2)`` pixels and
``bearing = atan((W / 2 - u) / f)`` for image column ``u`` (continuous, 0 at the left
edge of the image, W at the right edge), positive to the left as in ROS (z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

# Raspberry Pi Camera v2 horizontal field of view (system brief).
DEFAULT_HFOV_DEG = 62.2


@dataclass
class ColdRegion:
    """A detected cold region.

    cx, cy: centroid in pixel-index coordinates (pixel (0, 0) centre at (0, 0)).
    area: pixels in the region. bearing: radians in the camera frame, + to the left.
    """

    cx: float
    cy: float
    area: float
    bearing: float


def column_to_bearing(cx: float, image_width: int, hfov_deg: float = DEFAULT_HFOV_DEG) -> float:
    """Bearing (rad, + left) of continuous image column ``cx`` (0 = left edge, W = right
    edge) with a pinhole model of horizontal field of view ``hfov_deg``."""
    if image_width <= 0:
        raise ValueError(f"image_width must be > 0, got {image_width}")
    half = image_width / 2.0
    focal = half / math.tan(math.radians(hfov_deg) / 2.0)
    return math.atan((half - cx) / focal)


def detect_cold_region(
    image_rgb: np.ndarray,
    min_area: float = 50,
    hue: tuple[int, int] = (100, 140),
    sat: tuple[int, int] = (50, 255),
    val: tuple[int, int] = (50, 255),
    hfov_deg: float = DEFAULT_HFOV_DEG,
) -> ColdRegion | None:
    """The largest cold (blue) region of an RGB uint8 image (H, W, 3), or None when no
    region of at least ``min_area`` pixels passes the HSV thresholds."""
    image = np.asarray(image_rgb)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise ValueError(f"expected an (H, W, 3) uint8 RGB image, got {image.shape} {image.dtype}")
    hsv = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)
    lower = np.array([hue[0], sat[0], val[0]], dtype=np.uint8)
    upper = np.array([hue[1], sat[1], val[1]], dtype=np.uint8)
    mask = cv2.inRange(hsv, lower, upper)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if n <= 1:
        return None
    areas = stats[1:, cv2.CC_STAT_AREA]  # label 0 is the background
    best = int(np.argmax(areas)) + 1
    if areas[best - 1] < min_area:
        return None
    moments = cv2.moments((labels == best).astype(np.uint8), binaryImage=True)
    if moments["m00"] == 0:  # cannot happen for a non-empty region; guard the division
        return None
    cx, cy = moments["m10"] / moments["m00"], moments["m01"] / moments["m00"]
    # Pixel index i spans [i, i + 1) in continuous columns, hence the half pixel.
    bearing = column_to_bearing(cx + 0.5, image.shape[1], hfov_deg)
    return ColdRegion(float(cx), float(cy), float(moments["m00"]), bearing)


@dataclass
class TriangulationResult:
    """Leak position (map frame, m) from ``n`` bearing lines, with covariance (m^2) and
    the RMS perpendicular distance (m) of the lines from the point."""

    x: float
    y: float
    cov: np.ndarray
    n: int
    rms_residual: float = 0.0
    bearing_std: float = 0.0

    def to_record(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        return {
            "x": float(self.x),
            "y": float(self.y),
            "cov": [[float(v) for v in row] for row in np.asarray(self.cov)],
            "n": int(self.n),
            "rms_residual": float(self.rms_residual),
            "bearing_std": float(self.bearing_std),
        }


def triangulate(
    observations: list[tuple[float, float, float]],
    bearing_std: float = math.radians(2.0),
    min_separation_deg: float = 10.0,
) -> TriangulationResult | None:
    """Least-squares intersection of bearing rays ``(camera x, camera y, bearing)`` (map
    frame) that minimises the range-weighted perpendicular distances to the rays.

    Returns None with fewer than two rays, when no two rays differ in direction by at
    least ``min_separation_deg`` (mod 180 deg: near-parallel lines give no fix), or when
    the point lies behind a camera.

    Uncertainty model: each bearing carries independent Gaussian angular noise of
    standard deviation ``sigma``, so ray i misses the point by a perpendicular
    distance of standard deviation ``r_i * sigma`` at range ``r_i``. The point is the
    weighted least-squares solution (weights ``1 / r_i^2``, ranges from an unweighted
    first solve) and ``cov = sigma^2 (A^T W A)^-1``. ``sigma`` is ``bearing_std`` (the
    prior: heading and pixel errors), raised to the residual estimate
    ``sqrt(sum (d_i / r_i)^2 / (n - 2))`` when more than two rays disagree more than it
    allows (two rays always meet exactly, so they cannot estimate it).
    """
    obs = np.asarray(observations, dtype=float).reshape(-1, 3)
    if len(obs) < 2 or not np.all(np.isfinite(obs)):
        return None
    origins, theta = obs[:, :2], obs[:, 2]
    if _max_separation(theta) < math.radians(min_separation_deg):
        return None
    normals = np.column_stack([-np.sin(theta), np.cos(theta)])
    rhs = np.einsum("ij,ij->i", normals, origins)
    point = np.linalg.lstsq(normals, rhs, rcond=None)[0]
    ranges = np.maximum(np.hypot(*(point - origins).T), 1e-3)
    weights = 1.0 / ranges**2
    info = normals.T @ (normals * weights[:, None])
    point = np.linalg.solve(info, normals.T @ (rhs * weights))
    directions = np.column_stack([np.cos(theta), np.sin(theta)])
    along = np.einsum("ij,ij->i", directions, point - origins)
    if np.any(along <= 0):
        return None
    resid = normals @ point - rhs
    ranges = np.maximum(along, 1e-3)
    sigma = bearing_std
    if len(obs) > 2:
        sigma = max(sigma, math.sqrt(float(np.sum((resid / ranges) ** 2)) / (len(obs) - 2)))
    info = normals.T @ (normals / ranges[:, None] ** 2)
    cov = sigma**2 * np.linalg.inv(info)
    rms = math.sqrt(float(np.mean(resid**2)))
    return TriangulationResult(float(point[0]), float(point[1]), cov, len(obs), rms, sigma)


def _max_separation(theta: np.ndarray) -> float:
    """Largest angle (rad, in [0, pi/2]) between any two lines of directions ``theta``."""
    diff = np.abs(theta[:, None] - theta[None, :]) % math.pi
    return float(np.max(np.minimum(diff, math.pi - diff)))
