"""New-obstacle detection: compare what the LiDAR sees with the original map.

Two detectors with one interface (``integrate`` a scan, ``detect`` the obstacles, each a
:class:`~eva_missions.perception.obstacle_common.DetectedObstacle`):

* ``"baseline"``: :class:`~eva_missions.perception.obstacle_baseline.BaselineDetector`,
  the original pipeline with its known faults, to measure against;
* ``"expected_range"``:
  :class:`~eva_missions.perception.expected_range.ExpectedRangeDetector`, the better
  method (beams compared with the range the original map predicts, after scan-to-map
  alignment, :mod:`eva_missions.perception.scan_matching`).

This module picks one by name (:func:`make_detector`) and lists the objects of the
original map that beams now pass through (:func:`removed_objects`).
"""

from __future__ import annotations

from dataclasses import fields
from typing import Any, TypeVar

import cv2
import numpy as np

from eva_missions.gridmap import GridMap
from eva_missions.perception.expected_range import ExpectedRangeDetector, ExpectedRangeParams
from eva_missions.perception.obstacle_baseline import BaselineDetector, BaselineParams

Detector = BaselineDetector | ExpectedRangeDetector
METHODS = ("baseline", "expected_range")  # the names make_detector knows

_Params = TypeVar("_Params", BaselineParams, ExpectedRangeParams)


def _check_params(cls: type[_Params], params: dict[str, Any]) -> _Params:
    """``cls(**params)``; a name that is not one of its fields raises ``TypeError``."""
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(params) - names)
    if unknown:
        raise TypeError(f"unknown {cls.__name__} field(s): {', '.join(unknown)}")
    return cls(**params)


def make_detector(
    method: str = "expected_range", static: GridMap | None = None, **params: Any
) -> Detector:
    """A detector by name: ``"baseline"`` or ``"expected_range"`` (the better method).

    ``params`` override fields of :class:`BaselineParams` / :class:`ExpectedRangeParams`;
    an unknown field raises ``TypeError``, an unknown method ``ValueError``.
    """
    if static is None:
        raise TypeError("make_detector needs the original map (static)")
    if method == "baseline":
        return BaselineDetector(static, _check_params(BaselineParams, params))
    if method == "expected_range":
        return ExpectedRangeDetector(static, _check_params(ExpectedRangeParams, params))
    raise ValueError(f"unknown obstacle detection method '{method}' ({', '.join(METHODS)})")


def removed_objects(
    detector: Detector,
    min_passes: int = 5,
    max_hit_fraction: float = 0.1,
    min_cells: int = 4,
) -> list[dict[str, float]]:
    """Objects of the original map that beams now pass through.

    Cells occupied in the original map that at least ``min_passes`` scans went through
    (as the first mapped cell on a beam that reached clearly farther than the map
    allows, see :class:`ExpectedRangeDetector`) and that were hit in at most
    ``max_hit_fraction`` of the scans that observed them, grouped into 8-connected groups
    (after a 3 x 3 closing) of at least ``min_cells`` cells. Each group is
    ``{x, y, size, cells}``: the centre of its cells, its largest extent (m) and its cell
    count; largest first. A detector without such counts (the baseline) gives ``[]``.
    """
    counts = getattr(detector, "removal_counts", None)
    if counts is None:
        return []
    passes, hits = counts()
    static = detector.static
    mask = static.occupied & (passes >= min_passes) & (hits <= max_hit_fraction * (hits + passes))
    closed = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
    n, labels = cv2.connectedComponents(closed, connectivity=8)
    out = []
    for k in range(1, n):
        rows, cols = np.nonzero((labels == k) & mask)
        if rows.size < min_cells:
            continue
        xs, ys = static.cell_to_world(cols, rows)
        (_, _), (w, h), _ = cv2.minAreaRect(np.column_stack([cols, rows]).astype(np.float32))
        out.append(
            {
                "x": round(float(xs.mean()), 4),
                "y": round(float(ys.mean()), 4),
                "size": round(float((max(w, h) + 1.0) * static.resolution), 4),
                "cells": int(rows.size),
            }
        )
    return sorted(out, key=lambda g: -g["size"])
