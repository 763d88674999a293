"""The planned path of a running goal, as the SDK puts it on the wire.

A driver whose planner it can read (the simulator's, a robot's global plan) puts the
plan under ``feedback["plan"]`` of its :class:`~eva_backend.messages.Progress`: any
sequence of ``[x, y]`` (or ``[x, y, yaw]``) points in the map frame, a list or an
``(N, 2)`` array, as long as it likes. The goal table takes it out of the feedback and
keeps it on the goal's record, decimated to at most ``MAX_PLAN_POINTS`` points
(Ramer-Douglas-Peucker with a tolerance of ``PLAN_TOLERANCE_M``, doubled until the plan
fits; coordinates rounded to the centimetre), counting each change in ``plan_rev``.
A plan is looked at again only when the driver hands over another object, and at most
every ``PLAN_MIN_PERIOD_S`` of backend time, so that the plan costs nothing per step.

On the wire (``docs/protocol.md``) the snapshot's feedback carries ``plan_rev`` only;
``action/<name>/result`` carries ``plan`` as well. A driver without a plan omits it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

MAX_PLAN_POINTS = 50
PLAN_TOLERANCE_M = 0.02  # the first try; doubled until the plan fits MAX_PLAN_POINTS
PLAN_MIN_PERIOD_S = 0.5  # backend seconds between two looks at a changing plan


def decimate(
    points: Any, max_points: int = MAX_PLAN_POINTS, tolerance: float = PLAN_TOLERANCE_M
) -> list[list[float]] | None:
    """``points`` as at most ``max_points`` ``[x, y]`` (cm) that keep its shape within a
    tolerance grown as needed; None when it is not a sequence of finite points."""
    try:
        array = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        return None
    if array.ndim != 2 or array.shape[0] == 0 or array.shape[1] < 2:
        return None
    xy = array[:, :2]
    if not np.isfinite(xy).all():
        return None
    keep = _simplified(xy, tolerance)
    while len(keep) > max(2, max_points):
        tolerance *= 2.0
        keep = _simplified(xy, tolerance)
    return [[round(float(x), 2), round(float(y), 2)] for x, y in xy[keep]]


def _simplified(xy: np.ndarray, tolerance: float) -> list[int]:
    """Indices of the points Ramer-Douglas-Peucker keeps (the ends always)."""
    last = len(xy) - 1
    if last < 2:
        return list(range(last + 1))
    keep = {0, last}
    stack = [(0, last)]
    while stack:
        first, end = stack.pop()
        if end - first < 2:
            continue
        distance = _distances(xy[first + 1 : end], xy[first], xy[end])
        worst = int(np.argmax(distance))
        if distance[worst] > tolerance:
            middle = first + 1 + worst
            keep.add(middle)
            stack += [(first, middle), (middle, end)]
    return sorted(keep)


def _distances(points: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of each point to the segment a-b."""
    ab = b - a
    length2 = float(ab @ ab)
    distance: np.ndarray
    if length2 <= 0.0:
        distance = np.hypot(*(points - a).T)
        return distance
    s = np.clip((points - a) @ ab / length2, 0.0, 1.0)
    distance = np.hypot(*(points - (a + s[:, None] * ab)).T)
    return distance


class PlanKeeper:
    """The plan of the running goal: decimated when the driver's changes, rate-limited."""

    def __init__(self) -> None:
        self._raw: Any = None
        self._looked = -math.inf

    def update(self, record: Any, raw: Any, now: float) -> None:
        """Take the driver's ``raw`` plan for ``record`` (a GoalRecord): a new decimated
        plan and ``plan_rev`` + 1 when it changed."""
        if raw is self._raw or now - self._looked < PLAN_MIN_PERIOD_S:
            return
        self._raw, self._looked = raw, now
        plan = decimate(raw)
        if plan is not None and plan != record.plan:
            record.plan = plan
            record.plan_rev += 1
