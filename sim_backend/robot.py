"""The simulated robot's body: differential-drive kinematics and footprint collisions."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from eva_missions.geometry import wrap_angle
from eva_missions.gridmap import GridMap
from eva_missions.robot import WAFFLE_PI, RobotSpec
from sim_backend.geometry import Obstacle


@dataclass
class BodyState:
    x: float
    y: float
    yaw: float
    v: float = 0.0
    w: float = 0.0


class Body:
    """Integrates velocity commands at a fixed step; a step that would collide is refused.

    ``solid`` is the raster of everything the body cannot enter (walls, unknown space,
    obstacles of any height: the footprint hits low objects the LiDAR cannot see).
    Footprint samples are checked against the raster and against the obstacles' exact
    shapes, so a box is hit where it is, not where its cells are.
    """

    def __init__(
        self,
        pose: tuple[float, float, float],
        solid: np.ndarray,
        grid: GridMap,
        obstacles: list[Obstacle],
        spec: RobotSpec = WAFFLE_PI,
    ) -> None:
        self.state = BodyState(*pose)
        self.spec = spec
        self._solid = solid
        self._grid = grid
        self._obstacles = obstacles
        self._samples = _footprint_samples(spec)
        # Fast path of `collides`: a pose whose cell is farther than this from every solid
        # cell cannot have a footprint sample in one (see _solid_clearance).
        reach = float(np.hypot(self._samples[:, 0], self._samples[:, 1]).max())
        self._clear_beyond = reach + grid.resolution * math.sqrt(2.0) + 1e-6
        self._clearance = _solid_clearance(solid, grid.resolution)
        self.collisions = 0
        self.in_contact = False
        self.distance = 0.0
        # In a fleet: True when a footprint at the pose would overlap another robot (the
        # fleet counts those contacts itself; ``collisions`` stays walls and obstacles).
        self.blocked_by: Callable[[tuple[float, float, float]], bool] | None = None

    @property
    def pose(self) -> tuple[float, float, float]:
        return (self.state.x, self.state.y, self.state.yaw)

    def teleport(self, pose: tuple[float, float, float]) -> None:
        self.state = BodyState(*pose)

    def collides(self, pose: tuple[float, float, float]) -> bool:
        """True when a footprint sample at ``pose`` is off the map, in a solid cell or
        inside an obstacle's exact shape."""
        x, y, yaw = pose
        near = [o for o in self._obstacles if _near(o, x, y)]
        if not near and not self._near_solid(x, y):
            return False  # same answer as the sample test below, without it
        c, s = math.cos(yaw), math.sin(yaw)
        px = x + c * self._samples[:, 0] - s * self._samples[:, 1]
        py = y + s * self._samples[:, 0] + c * self._samples[:, 1]
        ix, iy = self._grid.world_to_cell(px, py)
        inside = self._grid.in_bounds(ix, iy)
        if not inside.all() or self._solid[iy, ix].any():
            return True
        return any(bool(o.contains(px, py).any()) for o in near)

    def _near_solid(self, x: float, y: float) -> bool:
        """False only when no footprint sample at ``(x, y)``, any yaw, can be in a solid
        cell or off the map: a sample is within ``reach`` of the centre, so its cell
        centre is within ``reach + sqrt(2) * resolution`` of the centre's cell centre."""
        g = self._grid
        ix = math.floor((x - g.origin[0]) / g.resolution) + 1  # +1: the clearance's padding
        iy = math.floor((y - g.origin[1]) / g.resolution) + 1
        rows, cols = self._clearance.shape
        if not (0 <= ix < cols and 0 <= iy < rows):
            return True
        return bool(self._clearance[iy, ix] <= self._clear_beyond)

    def step(self, v: float, w: float, dt: float) -> None:
        """Apply a command for ``dt`` seconds, clipped to the robot's limits."""
        v = min(max(float(v), -self.spec.max_linear), self.spec.max_linear)
        w = min(max(float(w), -self.spec.max_angular), self.spec.max_angular)
        st = self.state
        yaw_mid = st.yaw + 0.5 * w * dt
        new = (
            st.x + v * dt * math.cos(yaw_mid),
            st.y + v * dt * math.sin(yaw_mid),
            wrap_angle(st.yaw + w * dt),
        )
        if (v != 0.0 or w != 0.0) and self.collides(new):
            if not self.in_contact:
                self.collisions += 1
            self.in_contact = True
            self.state = BodyState(st.x, st.y, st.yaw, 0.0, 0.0)
            return
        self.in_contact = False
        if (v != 0.0 or w != 0.0) and self.blocked_by is not None and self.blocked_by(new):
            self.state = BodyState(st.x, st.y, st.yaw, 0.0, 0.0)
            return
        self.distance += abs(v) * dt
        self.state = BodyState(new[0], new[1], new[2], v, w)


def _near(obstacle: Obstacle, x: float, y: float) -> bool:
    reach = obstacle.bounding_radius() + WAFFLE_PI.circumscribed_radius + 0.05
    return math.hypot(obstacle.center[0] - x, obstacle.center[1] - y) < reach


def _solid_clearance(solid: np.ndarray, resolution: float) -> np.ndarray:
    """Distance (m) from each cell centre to the nearest solid cell centre, on the grid
    padded by one solid cell (off the map is solid). Exact Euclidean transform."""
    free = np.pad(~np.asarray(solid, dtype=bool), 1, constant_values=False).astype(np.uint8)
    if not free.any():
        return np.zeros(free.shape, dtype=np.float32)
    d = cv2.distanceTransform(free, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    return d * np.float32(resolution)


def _footprint_samples(spec: RobotSpec, step: float = 0.025) -> np.ndarray:
    """Points on the footprint's outline and inside it, in the robot frame."""
    hl, hw = spec.length / 2.0, spec.width / 2.0
    xs = np.linspace(-hl, hl, max(2, int(spec.length / step) + 1))
    ys = np.linspace(-hw, hw, max(2, int(spec.width / step) + 1))
    gx, gy = np.meshgrid(xs, ys)
    return np.stack([gx.ravel(), gy.ravel()], axis=1)
