"""The original obstacle-detection pipeline, kept as the baseline to measure against.

The pipeline of the system brief ("Obstacle detection"), with its parameters as
defaults: a log-odds grid ray-traced from the estimated pose; occupied cells not in the
original map dilated by a disc of 6 cells; closing and opening 2 x 2; a mask of the
map's known area; external contours and their centroids.

Its known faults are kept on purpose, so that it stays a faithful baseline: a single hit
can make an obstacle, an obstacle closer to a wall than the dilation is erased, the
centroid of the seen face is biased toward the robot, obstacles that stop being seen are
dropped. One implementation artefact is not kept: ``cv2.morphologyEx`` with a 2 x 2
kernel moves the mask one cell toward +x, +y per closing or opening (0.14 m for both, see
:func:`~eva_missions.perception.obstacle_common.square_morphology`);
``BaselineParams.opencv_even_kernel_shift`` restores it. The original had no
removed-object detection, and the baseline reports none.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from eva_missions.gridmap import GridMap
from eva_missions.perception.obstacle_common import (
    DetectedObstacle,
    Tracker,
    cells_to_world,
    contour_centroid,
    disc_kernel,
    known_area_mask,
    pose_certain,
    square_morphology,
)
from eva_missions.perception.occupancy import LogOddsGrid, Pose


@dataclass
class BaselineParams:
    """The original pipeline's settings (log-odds in log10 odds; sizes in cells)."""

    p_hit: float = 0.75
    p_miss: float = 0.45
    clamp: tuple[float, float] = (-2.0, 3.5)
    occupied_threshold: float = 0.35
    dilation_radius_cells: int = 6
    close_size: int = 2  # 0 or 1: no closing
    open_size: int = 2  # 0 or 1: no opening
    max_pose_std: float = math.inf  # the original integrated every scan, turning or not
    max_angular_speed: float = math.inf
    range_min: float = 0.0
    trace_no_return: bool = True
    track_gate: float = 0.3  # m, for ids only: the original kept no tracks
    # OpenCV's morphologyEx with an even kernel (2 x 2) shifts each closing and opening by
    # one cell toward +x, +y (0.1 m, 0.14 m diagonally, for both); True reproduces that.
    opencv_even_kernel_shift: bool = False


class BaselineDetector:
    """The original obstacle detector (see the module doc); ``grid`` is its new map.

    ``integrate`` a scan at the estimated pose, ``detect`` the obstacles of all scans so
    far (new ids each call for what is new; nothing is kept when it stops being seen).
    """

    def __init__(self, static: GridMap, params: BaselineParams | None = None) -> None:
        self.static = static
        self.params = params or BaselineParams()
        p = self.params
        self.grid = LogOddsGrid(
            static,
            p.p_hit,
            p.p_miss,
            p.clamp,
            p.occupied_threshold,
            trace_no_return=p.trace_no_return,
            range_min=p.range_min,
        )
        kernel = disc_kernel(p.dilation_radius_cells)
        self.static_dilated: np.ndarray = cv2.dilate(static.occupied.astype(np.uint8), kernel) > 0
        self.known_mask = known_area_mask(static)
        self.scans_skipped = 0
        self._tracker = Tracker(p.track_gate, keep_lost=False)

    @property
    def scans_integrated(self) -> int:
        """Scans ray-traced into the grid so far."""
        return self.grid.scans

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
        """Ray-trace one scan taken at the estimated ``pose`` into the new grid."""
        p = self.params
        if not pose_certain(pose_std, angular_speed, p.max_pose_std, p.max_angular_speed):
            self.scans_skipped += 1
            return
        self.grid.integrate(pose, ranges, angle_min, angle_increment, range_max)

    def obstacle_mask(self) -> np.ndarray:
        """Bool: new-grid cells left after dilation, subtraction, morphology and mask."""
        p = self.params
        diff: np.ndarray = (self.grid.occupied() & ~self.static_dilated).astype(np.uint8)
        shift = p.opencv_even_kernel_shift
        diff = square_morphology(diff, cv2.MORPH_CLOSE, p.close_size, shift)
        diff = square_morphology(diff, cv2.MORPH_OPEN, p.open_size, shift)
        return (diff > 0) & self.known_mask

    def detect(self) -> list[DetectedObstacle]:
        """Obstacles in the current grid: one per external contour of the mask."""
        mask = self.obstacle_mask().astype(np.uint8)
        contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        prob = self.grid.probability()
        found = [self._obstacle(c, mask.shape, prob) for c in contours]
        return self._tracker.update(found)

    def _obstacle(
        self, contour: np.ndarray, shape: tuple[int, int], prob: np.ndarray
    ) -> DetectedObstacle:
        res = self.static.resolution
        col, row = contour_centroid(contour)
        x, y = cells_to_world(self.static, np.array([col]), np.array([row]))[0]
        (_, _), (w, h), _ = cv2.minAreaRect(contour.astype(np.float32))
        width, length = sorted(((w + 1.0) * res, (h + 1.0) * res))  # contour runs through centres
        inside = np.zeros(shape, np.uint8)
        cv2.drawContours(inside, [contour], -1, 1, thickness=cv2.FILLED)
        cells = inside > 0
        pts = contour.reshape(-1, 2)
        return DetectedObstacle(
            id=0,
            x=x,
            y=y,
            size=length,
            width=width,
            length=length,
            outline=cells_to_world(self.static, pts[:, 0], pts[:, 1]),
            scans=int(self.grid.hits[cells].max(initial=0)),
            confidence=float(prob[cells].mean()) if cells.any() else 0.0,
            shape="blob",
        )

    def reset(self) -> None:
        """Forget every scan and every obstacle id."""
        self.grid.reset()
        self._tracker = Tracker(self.params.track_gate, keep_lost=False)
