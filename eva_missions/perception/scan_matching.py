"""Scan-to-map alignment: correct a few centimetres of pose error against the original map.

:class:`MapField` is a signed distance field of the original map's wall surfaces;
:func:`align_scan` moves an estimated pose so that a scan's wall returns lie on those
surfaces (Gauss-Newton with robust weights and a weak prior on the estimate). The
expected-range obstacle detector aligns every scan this way before it compares the
beams with the map (:mod:`eva_missions.perception.expected_range`).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from eva_missions.gridmap import GridMap
from eva_missions.perception.occupancy import Pose


class AlignSettings(Protocol):
    """The settings :func:`align_scan` reads (``ExpectedRangeParams`` has them)."""

    range_min: float  # returns closer than this are not used
    align_iterations: int
    align_inlier: float  # ends farther than this from a mapped wall do not pull
    align_huber: float
    align_prior_xy: float  # std of the weak prior on the estimated pose
    align_prior_yaw: float
    align_max_shift: float  # larger corrections are not trusted
    align_max_turn: float
    align_min_beams: int


class MapField:
    """Signed distance (m) to the original map's wall surfaces, for scan alignment.

    Positive in free space, negative inside walls; sampled bilinearly with its gradient.
    The wall surface is put ``wall_offset_cells`` inside each surface cell from its free
    side: 0 puts it on the cell boundary (a world made from the map, as the simulator's
    walls are), 0.5 at the cell centre (the average for a SLAM map of a real room, whose
    cells are marked where the surface passes through them).
    """

    def __init__(self, static: GridMap, solid: np.ndarray, wall_offset_cells: float = 0.0) -> None:
        res = static.resolution
        from scipy.ndimage import distance_transform_edt  # lazy: a slow import

        outside = distance_transform_edt(~solid) * res  # to the nearest solid cell centre
        inside = distance_transform_edt(solid) * res  # to the nearest free cell centre
        edge = np.where(solid, res / 2.0 - inside, outside - res / 2.0)  # 0 on cell edges
        self.values = np.clip(edge + wall_offset_cells * res, -0.3, 0.5)
        self._flat = self.values.ravel()
        self.res, self.origin = res, static.origin
        self.shape = solid.shape

    def sample(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Field value and its x/y gradient at map points (clamped to the grid)."""
        h, w = self.shape
        gx = (x - self.origin[0]) / self.res - 0.5
        gy = (y - self.origin[1]) / self.res - 0.5
        i0 = np.clip(np.floor(gx).astype(np.int64), 0, w - 2)
        j0 = np.clip(np.floor(gy).astype(np.int64), 0, h - 2)
        fx, fy = np.clip(gx - i0, 0.0, 1.0), np.clip(gy - j0, 0.0, 1.0)
        flat, k = self._flat, j0 * w + i0
        f00, f10, f01, f11 = flat[k], flat[k + 1], flat[k + w], flat[k + w + 1]
        val = (1 - fx) * (1 - fy) * f00 + fx * (1 - fy) * f10 + (1 - fx) * fy * f01 + fx * fy * f11
        dx = ((1 - fy) * (f10 - f00) + fy * (f11 - f01)) / self.res
        dy = ((1 - fx) * (f01 - f00) + fx * (f11 - f10)) / self.res
        return val, dx, dy

    def nearest(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Field value of the cell holding each point; off the grid counts as a wall."""
        ix = np.floor((x - self.origin[0]) / self.res).astype(np.int64)
        iy = np.floor((y - self.origin[1]) / self.res).astype(np.int64)
        inb = (ix >= 0) & (iy >= 0) & (ix < self.shape[1]) & (iy < self.shape[0])
        out = np.zeros(x.shape)
        out[inb] = self.values[iy[inb], ix[inb]]
        return out


def align_scan(
    field_: MapField,
    pose: Pose,
    ranges: np.ndarray,
    rel_angles: np.ndarray,
    params: AlignSettings,
) -> tuple[tuple[float, float, float], bool]:
    """Scan-to-map alignment: the pose near ``pose`` that puts wall returns on the walls.

    Gauss-Newton on the squared field values at the beam ends, with Huber weights, only
    ends within ``align_inlier`` of a wall, and a weak Gaussian prior on ``pose`` (so a
    corridor's free direction stays where the estimate put it). Returns the pose and
    whether it was accepted (enough beams, correction within the limits).
    """
    p0 = np.array([float(pose[0]), float(pose[1]), float(pose[2])])
    ok = np.isfinite(ranges) & (ranges >= params.range_min)
    r, a_rel = ranges[ok], rel_angles[ok]
    prior = np.diag([1.0 / params.align_prior_xy**2] * 2 + [1.0 / params.align_prior_yaw**2]) * (
        params.align_huber**2
    )
    x = p0.copy()
    for _ in range(params.align_iterations):
        a = x[2] + a_rel
        ca, sa = np.cos(a), np.sin(a)
        f, gx, gy = field_.sample(x[0] + r * ca, x[1] + r * sa)
        inlier = np.abs(f) < params.align_inlier
        if int(inlier.sum()) < params.align_min_beams:
            return (float(p0[0]), float(p0[1]), float(p0[2])), False
        af = np.abs(f[inlier])
        w = np.where(af <= params.align_huber, 1.0, params.align_huber / np.maximum(af, 1e-12))
        jac = np.column_stack([gx, gy, r * (gy * ca - gx * sa)])[inlier]
        hess = (jac * w[:, None]).T @ jac + prior
        grad = (jac * w[:, None]).T @ f[inlier] + prior @ (x - p0)
        step = -np.linalg.solve(hess, grad)
        x += step
        if np.hypot(step[0], step[1]) < 1e-4 and abs(step[2]) < 1e-4:
            break
    shift = math.hypot(x[0] - p0[0], x[1] - p0[1])
    accepted = shift <= params.align_max_shift and abs(x[2] - p0[2]) <= params.align_max_turn
    best = x if accepted else p0
    return (float(best[0]), float(best[1]), float(best[2])), accepted
