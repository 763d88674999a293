"""Conversions between ROS 1 messages and Eva's (pure functions; they take the message
objects, so this module imports no ROS package itself)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import cv2
import numpy as np

from eva_missions.geometry import yaw_from_quaternion
from eva_missions.gridmap import FREE, OCCUPIED, UNKNOWN, GridMap

# nav_msgs/OccupancyGrid: 0..100 occupancy probability, -1 unknown. map_server writes 0
# for free and 100 for occupied; amcl and move_base treat >= 65 as occupied.
OCCUPIED_FROM = 65
FREE_BELOW = 20


def yaw_of(q: Any) -> float:
    """Yaw (rad) of a geometry_msgs/Quaternion."""
    return yaw_from_quaternion(q.x, q.y, q.z, q.w)


def grid_of(msg: Any) -> GridMap:
    """A GridMap of a nav_msgs/OccupancyGrid (row 0 at the map's bottom in both)."""
    info = msg.info
    if abs(yaw_of(info.origin.orientation)) > 1e-6:
        raise ValueError("rotated map origins are not supported")
    raw = np.asarray(msg.data, dtype=np.int16).reshape(info.height, info.width)
    grid = np.full(raw.shape, UNKNOWN, np.int8)
    grid[(raw >= 0) & (raw < FREE_BELOW)] = FREE
    grid[raw >= OCCUPIED_FROM] = OCCUPIED
    return GridMap(
        grid, float(info.resolution), (float(info.origin.position.x), float(info.origin.position.y))
    )


def occupancy_data(grid: GridMap) -> list[int]:
    """The ``data`` of an OccupancyGrid for ``grid`` (row-major from the bottom row)."""
    out = np.full(grid.grid.shape, -1, np.int8)
    out[grid.grid == FREE] = 0
    out[grid.grid == OCCUPIED] = 100
    return out.ravel().tolist()


def covariance3(cov6: Any) -> tuple[float, ...]:
    """The (x, y, yaw) 3x3 block of a row-major 6x6 pose covariance."""
    c = np.asarray(cov6, dtype=float).reshape(6, 6)
    idx = [0, 1, 5]
    return tuple(float(v) for v in c[np.ix_(idx, idx)].ravel())


def covariance6(cov3: np.ndarray) -> list[float]:
    """A row-major 6x6 pose covariance with ``cov3`` as its (x, y, yaw) block."""
    c = np.zeros((6, 6))
    idx = [0, 1, 5]
    c[np.ix_(idx, idx)] = np.asarray(cov3, dtype=float).reshape(3, 3)
    return c.ravel().tolist()


def rgb_of_image(msg: Any) -> np.ndarray:
    """An (H, W, 3) uint8 RGB array of a sensor_msgs/Image (rgb8, bgr8, mono8, rgba8, bgra8)."""
    channels = {"rgb8": 3, "bgr8": 3, "mono8": 1, "rgba8": 4, "bgra8": 4}
    n = channels.get(msg.encoding)
    if n is None:
        raise ValueError(f"image encoding '{msg.encoding}' is not supported")
    rows = np.frombuffer(bytes(msg.data), np.uint8).reshape(msg.height, msg.step)
    img = rows[:, : msg.width * n].reshape(msg.height, msg.width, n)
    if msg.encoding == "bgr8":
        return np.ascontiguousarray(img[:, :, ::-1])
    if msg.encoding == "mono8":
        return np.repeat(img, 3, axis=2)
    if msg.encoding == "bgra8":
        return np.ascontiguousarray(img[:, :, 2::-1])
    return np.ascontiguousarray(img[:, :, :3])


def rgb_of_compressed(msg: Any) -> np.ndarray:
    """An RGB array of a sensor_msgs/CompressedImage (jpeg or png)."""
    bgr = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"cannot decode a '{msg.format}' compressed image")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def scan_ranges(msg: Any) -> np.ndarray:
    """LaserScan ranges with every non-return (nan, inf, out of [range_min, range_max]) inf."""
    r = np.asarray(msg.ranges, dtype=float)
    bad = ~np.isfinite(r) | (r < msg.range_min) | (r > msg.range_max)
    return np.where(bad, np.inf, r)


def pair_scans_with_poses(
    msgs: list[Any], lookup: Callable[[Any], Any | None], now: float, wait_s: float
) -> tuple[list[tuple[Any, Any]], list[Any]]:
    """Each LaserScan with the transform ``lookup`` finds at its own stamp, and the scans
    that have none yet and are younger than ``wait_s`` (to try again).

    A scan is never placed at another time's pose: tf comes on its own connection and lags
    under load, and a scan drawn at a pose from even 0.1 s away draws false walls while
    the robot turns. So a scan waits a little for tf at its stamp, as tf's MessageFilter
    does, and is dropped after that (also while the robot is not localised)."""
    placed, waiting = [], []
    for msg in msgs:
        tf = lookup(msg.header.stamp)
        if tf is not None:
            placed.append((msg, tf))
        elif now - msg.header.stamp.to_sec() < wait_s:
            waiting.append(msg)
    return placed, waiting
