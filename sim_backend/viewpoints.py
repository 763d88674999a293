"""Candidate robot poses on a circle around a target: where to stand to see or circle it.

Pure functions of a :class:`~sim_backend.costmap.Costmap` and a planner; the backend
serves them as ``srv/view_poses``. A candidate sits on the circle of ``radius`` around
the target at one of ``n`` evenly spaced angles (angle 0 = +x), and qualifies when

* ``fits``: the robot footprint (grown by ``padding``) overlaps no obstacle cell of the
  current costmap: static walls, UNKNOWN cells (unknown is not free) and the dynamic
  layer (newly seen obstacles), plus the cells of ``obstacles_grid`` when given;
* ``line_of_sight``: the segment from the camera (the robot centre) to the target
  crosses no obstacle cell, except within ``target_clearance(size)`` of the target,
  where the target itself is;
* it is reachable: the planner finds a path from the robot's pose.

Qualifying candidates come first, ranked by the planned path's length (not the
straight-line distance), then the others in angle order.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from eva_missions.geometry import wrap_angles
from sim_backend.costmap import Costmap

PlanFn = Callable[[tuple[float, float], tuple[float, float]], "np.ndarray | None"]
Candidate = dict[str, object]


def target_clearance(size: float) -> float:
    """Distance from the target's centre inside which the line of sight is not checked.

    The half-diagonal of a square of side ``size`` plus 5 cm, so that a box seen
    corner-on (and range noise on its marked cells) does not hide itself.
    """
    return 0.5 * math.sqrt(2.0) * max(float(size), 0.0) + 0.05


def candidate_poses(
    target_xy: Sequence[float], radius: float, n: int, tangent: bool = False
) -> np.ndarray:
    """``(n, 3)`` poses on the circle; facing the target (``angle - pi``), or along the
    counter-clockwise tangent (``angle + pi/2``) when ``tangent``."""
    angles = np.arange(n) * (2.0 * math.pi / n)
    yaw = angles + (0.5 * math.pi if tangent else -math.pi)
    yaw = wrap_angles(yaw)
    return np.column_stack(
        [
            target_xy[0] + radius * np.cos(angles),
            target_xy[1] + radius * np.sin(angles),
            yaw,
        ]
    )


def footprints_fit(
    costmap: Costmap,
    poses: np.ndarray,
    padding: float = 0.02,
    obstacles_grid: np.ndarray | None = None,
) -> np.ndarray:
    """Per pose: the padded footprint lies in known free space (see the module docstring).

    The extra ``obstacles_grid`` is checked conservatively, against the disc of the
    footprint's circumscribed radius.
    """
    fits = ~costmap.footprints_collide(poses, padding=padding)
    if obstacles_grid is not None and fits.any():
        reach = costmap.robot.circumscribed_radius + padding
        iy, ix = np.nonzero(obstacles_grid)
        if iy.size:
            cx, cy = costmap.map.cell_to_world(ix, iy)
            d = np.hypot(cx[None, :] - poses[:, 0:1], cy[None, :] - poses[:, 1:2])
            fits &= ~(d < reach + 0.5 * costmap.resolution).any(axis=1)
    return fits


def line_of_sight(
    costmap: Costmap,
    origin_xy: Sequence[float],
    target_xy: Sequence[float],
    clearance: float,
    obstacles_grid: np.ndarray | None = None,
) -> bool:
    """True when no obstacle cell lies on the segment, up to ``clearance`` from the target.

    The segment is sampled every half cell; samples off the map count as blocked.
    """
    ox, oy = float(origin_xy[0]), float(origin_xy[1])
    tx, ty = float(target_xy[0]), float(target_xy[1])
    length = math.hypot(tx - ox, ty - oy)
    reach = length - clearance
    if reach <= 0.0:
        return True
    # Both ends on the (rectangular) map, or no sight: that also bounds the samples.
    end = (ox + (tx - ox) * reach / length, oy + (ty - oy) * reach / length)
    if not (costmap.map.contains(ox, oy) and costmap.map.contains(*end)):
        return False
    s = np.linspace(0.0, reach, max(2, int(math.ceil(reach / (0.5 * costmap.resolution))) + 1))
    px, py = ox + (tx - ox) * s / length, oy + (ty - oy) * s / length
    ix, iy = costmap.map.world_to_cell(px, py)
    inside = costmap.map.in_bounds(ix, iy)
    if not inside.all():
        return False
    blocked = costmap.obstacle[iy, ix]
    if obstacles_grid is not None:
        blocked = blocked | obstacles_grid[iy, ix]
    return not bool(blocked.any())


def view_candidates(
    costmap: Costmap,
    plan_fn: PlanFn,
    robot_pose: Sequence[float],
    target_xy: Sequence[float],
    radius: float = 1.0,
    n: int = 10,
    obstacles_grid: np.ndarray | None = None,
    *,
    target_size: float = 0.4,
    tangent: bool = False,
    padding: float = 0.02,
) -> list[Candidate]:
    """Candidates ``{pose, path_length, line_of_sight, fits}``, best first.

    ``path_length`` (m) is None when the candidate does not fit or no path reaches it.
    Only candidates that fit are planned to (a few ms each on the vg12 map).
    """
    if radius <= 0 or n < 1:
        raise ValueError("radius must be > 0 and n >= 1")
    poses = candidate_poses(target_xy, radius, n, tangent)
    fits = footprints_fit(costmap, poses, padding, obstacles_grid)
    clearance = target_clearance(target_size)
    start = (float(robot_pose[0]), float(robot_pose[1]))
    out: list[Candidate] = []
    for pose, ok in zip(poses, fits, strict=True):
        sight = line_of_sight(costmap, pose[:2], target_xy, clearance, obstacles_grid)
        length = _path_length(plan_fn(start, (float(pose[0]), float(pose[1])))) if ok else None
        out.append(
            {
                "pose": [round(float(v), 4) for v in pose],
                "path_length": None if length is None else round(length, 3),
                "line_of_sight": sight,
                "fits": bool(ok),
            }
        )
    return sorted(out, key=_rank)


def qualifies(candidate: Candidate, need_sight: bool = True) -> bool:
    """Fits, is reachable and (when ``need_sight``) sees the target."""
    return (
        bool(candidate["fits"])
        and candidate["path_length"] is not None
        and (bool(candidate["line_of_sight"]) or not need_sight)
    )


def _rank(candidate: Candidate) -> tuple[int, float]:
    length = candidate["path_length"]
    if qualifies(candidate) and isinstance(length, float):  # qualifies: a length (m)
        return (0, length)
    return (1, 0.0)  # stable sort keeps the rest in angle order


def _path_length(path: np.ndarray | None) -> float | None:
    if path is None:
        return None
    if len(path) < 2:
        return 0.0
    return float(np.hypot(*np.diff(path, axis=0).T).sum())
