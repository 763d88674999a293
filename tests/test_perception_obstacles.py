"""Obstacle detection: the log-odds grid, the baseline and the expected-range detector.

Everything runs on synthetic data built here: a rectangular room rasterised into a
GridMap (walls on cell boundaries, as in a world made from its map, like the simulator's),
obstacles as exact shapes (boxes as segments, cylinders as circles), and a small
vectorised ray caster that turns a pose into a 360-beam LDS-01 scan (Gaussian noise
0.01 m, ranges quantised to 0.015 m, nothing beyond 3.5 m). The robot's estimated pose
carries a slowly varying error (AR(1), 2.5 cm and 0.01 rad), larger while it turns.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
import pytest

from eva_missions.gridmap import FREE, OCCUPIED, UNKNOWN, GridMap
from eva_missions.perception.expected_range import ExpectedRangeDetector
from eva_missions.perception.obstacle_baseline import BaselineDetector, BaselineParams
from eva_missions.perception.obstacle_common import DetectedObstacle, contour_centroid
from eva_missions.perception.obstacles import make_detector, removed_objects
from eva_missions.perception.occupancy import LogOddsGrid, log10_odds, trace_scan
from eva_missions.perception.outline import fit_circle, fit_rectangle, refine_outline

RES = 0.05
RANGE_MAX = 3.5
INC = 2.0 * math.pi / 360
SIGMA = (0.025, 0.025, 0.01)  # pose error (m, m, rad)

# -- the synthetic world ----------------------------------------------------------------


def _fill(grid: np.ndarray, origin: tuple[float, float], box: Sequence[float], value: int) -> None:
    """Set every cell that overlaps the axis-aligned ``box`` (x0, x1, y0, y1)."""
    x0, x1, y0, y1 = box
    i0, i1 = math.floor((x0 - origin[0]) / RES + 1e-9), math.ceil((x1 - origin[0]) / RES - 1e-9)
    j0, j1 = math.floor((y0 - origin[1]) / RES + 1e-9), math.ceil((y1 - origin[1]) / RES - 1e-9)
    grid[max(j0, 0) : j1, max(i0, 0) : i1] = value


def room_map(
    w: float = 5.0, h: float = 4.0, mapped_boxes: Sequence[Sequence[float]] = ()
) -> GridMap:
    """Room interior [0, w] x [0, h] free, 0.1 m walls around it, unknown outside."""
    origin = (-0.4, -0.4)
    grid = np.full((round((h + 0.8) / RES), round((w + 0.8) / RES)), UNKNOWN, np.int8)
    _fill(grid, origin, (-0.1, w + 0.1, -0.1, h + 0.1), OCCUPIED)
    _fill(grid, origin, (0.0, w, 0.0, h), FREE)
    for box in mapped_boxes:
        _fill(grid, origin, box, OCCUPIED)
    return GridMap(grid, RES, origin)


def room_walls(w: float = 5.0, h: float = 4.0) -> list[tuple[float, float, float, float]]:
    return [(0, 0, w, 0), (w, 0, w, h), (w, h, 0, h), (0, h, 0, 0)]


def box_segments(cx: float, cy: float, a: float, b: float, yaw: float = 0.0) -> list[tuple]:
    """The four sides of an ``a`` x ``b`` box (``a`` along its yaw) centred on (cx, cy)."""
    c, s = math.cos(yaw), math.sin(yaw)
    corners = [
        (cx + c * u - s * v, cy + s * u + c * v)
        for u, v in ((-a / 2, -b / 2), (a / 2, -b / 2), (a / 2, b / 2), (-a / 2, b / 2))
    ]
    return [(*corners[i], *corners[(i + 1) % 4]) for i in range(4)]


@dataclass
class World:
    """What the LiDAR sees: wall segments, boxes (segments) and cylinders (circles)."""

    static: GridMap
    segments: list[tuple] = field(default_factory=list)
    circles: list[tuple[float, float, float]] = field(default_factory=list)
    truth: list[tuple[float, float]] = field(default_factory=list)

    def add_box(self, cx: float, cy: float, a: float, b: float, yaw: float = 0.0) -> World:
        self.segments += box_segments(cx, cy, a, b, yaw)
        self.truth.append((cx, cy))
        return self

    def add_cylinder(self, cx: float, cy: float, r: float) -> World:
        self.circles.append((cx, cy, r))
        self.truth.append((cx, cy))
        return self


def empty_world(w: float = 5.0, h: float = 4.0) -> World:
    return World(room_map(w, h), room_walls(w, h))


def cast(world: World, x: float, y: float, angles: np.ndarray) -> np.ndarray:
    """Exact range along each ray to the nearest segment or circle (inf if none)."""
    d = np.column_stack([np.cos(angles), np.sin(angles)])
    t = np.full(len(angles), np.inf)
    seg = np.asarray(world.segments, dtype=float)
    a, e = seg[:, :2] - (x, y), seg[:, 2:] - seg[:, :2]
    den = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        ts = (a[None, :, 0] * e[None, :, 1] - a[None, :, 1] * e[None, :, 0]) / den
        us = (a[None, :, 0] * d[:, None, 1] - a[None, :, 1] * d[:, None, 0]) / den
    ok = (np.abs(den) > 1e-12) & (ts > 1e-9) & (us >= 0.0) & (us <= 1.0)
    t = np.minimum(t, np.where(ok, ts, np.inf).min(axis=1))
    for cx, cy, r in world.circles:
        b = d @ np.array([x - cx, y - cy])
        disc = b * b - ((x - cx) ** 2 + (y - cy) ** 2 - r * r)
        tc = -b - np.sqrt(np.maximum(disc, 0.0))
        t = np.minimum(t, np.where((disc >= 0) & (tc > 0), tc, np.inf))
    return t


def lidar_scan(world: World, pose: Sequence[float], rng: np.random.Generator) -> np.ndarray:
    """LDS-01-like scan: noise 0.01 m, 0.015 m quantisation, inf beyond range_max."""
    r = cast(world, pose[0], pose[1], pose[2] + INC * np.arange(360))
    r = np.round((r + rng.normal(0.0, 0.01, r.shape)) / 0.015) * 0.015
    return np.where(r < RANGE_MAX, r, np.inf)


def route(waypoints: Sequence[tuple[float, float]], step: float = 0.052) -> list[tuple]:
    """(true pose, angular speed): straight legs at 0.26 m/s, 5 Hz; turns in place at 1 rad/s."""
    out: list[tuple] = []
    yaw = math.atan2(waypoints[1][1] - waypoints[0][1], waypoints[1][0] - waypoints[0][0])
    for (x0, y0), (x1, y1) in zip(waypoints[:-1], waypoints[1:], strict=True):
        goal = math.atan2(y1 - y0, x1 - x0)
        turn = math.remainder(goal - yaw, 2 * math.pi)
        n_turn = int(abs(turn) / 0.2)
        out += [((x0, y0, yaw + turn * (k + 1) / (n_turn + 1)), 1.0) for k in range(n_turn)]
        yaw = goal
        n = max(int(math.hypot(x1 - x0, y1 - y0) / step), 1)
        out += [((x0 + (x1 - x0) * k / n, y0 + (y1 - y0) * k / n, yaw), 0.0) for k in range(n)]
    return out


def drive(
    world: World,
    detectors: Sequence,
    waypoints: Sequence[tuple[float, float]],
    seed: int = 0,
    sigma: Sequence[float] = SIGMA,
) -> int:
    """Feed the scans of a drive along ``waypoints`` (with pose error) to the detectors."""
    rng = np.random.default_rng(seed)
    err = rng.normal(0.0, sigma, 3)
    poses = route(waypoints)
    for pose, w in poses:
        err = 0.9 * err + math.sqrt(1 - 0.81) * rng.normal(0.0, sigma, 3)  # AR(1)
        ranges = lidar_scan(world, pose, rng)
        turning = w > 0.5
        yaw_err = err[2] + (rng.normal(0.0, 0.03) if turning else 0.0)
        est = (pose[0] + err[0], pose[1] + err[1], pose[2] + yaw_err)
        for det in detectors:
            det.integrate(
                est,
                ranges,
                0.0,
                INC,
                RANGE_MAX,
                pose_std=0.06 if turning else 0.03,
                angular_speed=w,
            )
    return len(poses)


def match(found: Sequence[DetectedObstacle], truth: Sequence[tuple[float, float]], gate=0.35):
    """Centre errors of the true obstacles that were found, and the false obstacles."""
    free = list(found)
    errors = []
    for tx, ty in truth:
        if not free:
            break
        d = [math.hypot(o.x - tx, o.y - ty) for o in free]
        k = int(np.argmin(d))
        if d[k] <= gate:
            errors.append(d[k])
            free.pop(k)
    return errors, free


def both(static: GridMap) -> tuple[BaselineDetector, ExpectedRangeDetector]:
    return make_detector("baseline", static), make_detector("expected_range", static)


# -- the log-odds grid ---------------------------------------------------------------------


def test_log_odds_grid_hit_miss_and_no_return() -> None:
    static = room_map()
    grid = LogOddsGrid(static)
    ranges = np.full(360, np.inf)
    ranges[0] = 1.0  # along +x from (0.525, 0.225): ends in the cell holding (1.525, 0.225)
    grid.integrate((0.525, 0.225, 0.0), ranges, 0.0, INC, RANGE_MAX)
    ix0, iy = static.world_to_cell(0.525, 0.225)
    ix1, _ = static.world_to_cell(1.525, 0.225)
    assert grid.log_odds[iy, ix1] == pytest.approx(log10_odds(0.75))  # +0.477
    assert np.allclose(grid.log_odds[iy, ix0:ix1], log10_odds(0.45))  # -0.087
    assert grid.occupied()[iy, ix1] and grid.occupied().sum() == 1  # one hit is enough
    # inf (beam 90, along +y) clears up to range_max only, and marks nothing
    ixs, iys = static.world_to_cell(np.full(2, 0.525), 0.225 + np.array([3.4, 3.6]))
    assert grid.log_odds[iys[0], ixs[0]] < 0 and grid.log_odds[iys[1], ixs[1]] == 0
    as_json = [None if math.isinf(v) else float(v) for v in ranges]  # null: no return
    same = LogOddsGrid(static)
    same.integrate((0.525, 0.225, 0.0), as_json, 0.0, INC, RANGE_MAX)
    assert np.array_equal(same.log_odds, grid.log_odds)
    for _ in range(100):
        grid.integrate((0.525, 0.225, 0.0), ranges, 0.0, INC, RANGE_MAX)
    assert grid.log_odds.max() == pytest.approx(3.5) and grid.log_odds.min() == pytest.approx(-2.0)
    assert grid.hits[iy, ix1] == 101 and grid.misses[iy, ix1 - 1] == 101  # once per scan


def test_traced_beams_are_connected_digital_lines() -> None:
    static = room_map()
    rng = np.random.default_rng(1)
    ranges = rng.uniform(0.2, 2.2, 360)
    trace = trace_scan(static, (2.3, 1.9, 0.4), ranges, 0.0, INC, RANGE_MAX)
    cols, rows = trace.flat % static.width, trace.flat // static.width
    step = np.maximum(np.abs(np.diff(cols, axis=1)), np.abs(np.diff(rows, axis=1)))
    inside = trace.inside[:, 1:] & trace.inside[:, :-1]
    assert np.all(step[inside] == 1)  # 8-connected, one cell per step, as Bresenham
    ex, ey = static.world_to_cell(trace.end_x, trace.end_y)
    on_grid = static.in_bounds(ex, ey)
    assert on_grid.sum() > 340
    assert np.array_equal(trace.flat[trace.is_end][on_grid], (ey * static.width + ex)[on_grid])


# -- the baseline on hand-made grids ---------------------------------------------------------


def test_baseline_known_blob_gives_known_centroid() -> None:
    static = room_map(3.0, 2.0)
    det = BaselineDetector(static)
    ix, iy = static.world_to_cell(1.5, 1.0)
    det.grid.log_odds[iy : iy + 4, ix : ix + 6] = 2.0  # 0.30 x 0.20 m block
    found = det.detect()
    assert len(found) == 1
    o = found[0]
    x0, y0 = static.cell_to_world(ix, iy)
    assert (o.x, o.y) == pytest.approx((x0 + 2.5 * RES, y0 + 1.5 * RES), abs=1e-9)
    assert (o.width, o.length) == pytest.approx((0.2, 0.3), abs=1e-6)
    # A blob inside the 6-cell dilation of a wall is erased (the original's design).
    det.grid.log_odds[:] = 0.0
    ixw, iyw = static.world_to_cell(1.5, 0.2)
    det.grid.log_odds[iyw : iyw + 2, ixw : ixw + 2] = 2.0
    assert det.detect() == []


def test_zero_area_contours_do_not_crash() -> None:
    assert contour_centroid(np.array([[[4, 7]]], np.int32)) == (4.0, 7.0)
    line = np.array([[[2, 3]], [[2, 4]], [[2, 5]]], np.int32)
    assert cv2.moments(line)["m00"] == 0 and contour_centroid(line) == (2.0, 4.0)
    static = room_map(3.0, 2.0)
    det = BaselineDetector(static, BaselineParams(open_size=1))  # keep single cells
    ix, iy = static.world_to_cell(1.5, 1.0)
    det.grid.log_odds[iy, ix] = 1.0
    det.grid.log_odds[iy + 5 : iy + 8, ix] = 1.0  # a one-cell-wide line
    found = sorted(det.detect(), key=lambda o: o.y)
    assert len(found) == 2
    x, y = static.cell_to_world(ix, iy)
    assert (found[0].x, found[0].y) == pytest.approx((x, y))
    assert (found[1].x, found[1].y) == pytest.approx((x, y + 6 * RES))


def test_baseline_morphology_does_not_shift_obstacles() -> None:
    """OpenCV's 2 x 2 closing and opening each move a blob one cell to +x, +y."""
    static = room_map(3.0, 2.0)
    ix, iy = static.world_to_cell(1.5, 1.0)
    centres = []
    for shift in (False, True):
        det = BaselineDetector(static, BaselineParams(opencv_even_kernel_shift=shift))
        det.grid.log_odds[iy : iy + 4, ix : ix + 4] = 2.0
        (o,) = det.detect()
        centres.append((o.x, o.y))
    x0, y0 = static.cell_to_world(ix + 1.5, iy + 1.5)
    assert centres[0] == pytest.approx((x0, y0))
    assert centres[1] == pytest.approx((x0 + 2 * RES, y0 + 2 * RES))  # 0.14 m off


# -- both detectors on synthetic drives --------------------------------------------------------


def test_wall_seen_one_cell_off_is_not_an_obstacle() -> None:
    static = room_map()
    world = World(static, room_walls())
    world.segments[1] = (5.0 - RES, 0.0, 5.0 - RES, 4.0)  # right wall 1 cell inside the map's
    world.segments[2] = (5.0, 4.0 + RES, 0.0, 4.0 + RES)  # top wall 1 cell outside
    base, er = both(static)
    drive(world, [base, er], [(1.0, 1.0), (4.3, 1.0), (4.3, 3.2), (1.0, 3.2)], seed=2)
    assert base.detect() == []
    assert er.detect() == []


def test_two_objects_0p2_m_apart_are_two() -> None:
    world = empty_world().add_box(2.3, 2.0, 0.2, 0.2).add_box(2.7, 2.0, 0.2, 0.2)
    er = make_detector("expected_range", world.static)
    drive(world, [er], [(1.0, 1.0), (4.0, 1.0)], seed=3)
    found = er.detect()
    errors, false = match(found, world.truth)
    assert len(found) == 2 and len(errors) == 2 and not false
    assert max(errors) < 0.05


def test_obstacle_0p15_m_from_wall_found_by_er_erased_by_baseline() -> None:
    world = empty_world().add_cylinder(2.5, 0.2, 0.05)  # 0.10 m across, 0.15 m gap
    base, er = both(world.static)
    drive(world, [base, er], [(1.0, 1.0), (4.0, 1.0)], seed=4)
    errors, false = match(er.detect(), world.truth)
    assert len(errors) == 1 and errors[0] < 0.05 and not false
    assert base.detect() == []  # the 0.3 m dilation of the wall swallows it


def test_box_seen_from_one_side_centre_within_7cm() -> None:
    # A 0.40 m face toward the robot, 0.31 m deep; the robot stays in front of the face.
    world = empty_world().add_box(2.5, 2.0, 0.40, 0.31)
    base, er = both(world.static)
    drive(world, [base, er], [(2.35, 1.0), (2.65, 1.0), (2.35, 1.0), (2.65, 1.0)], seed=5)
    er_err, er_false = match(er.detect(), world.truth)
    base_err, _ = match(base.detect(), world.truth)
    print(f"\none face: expected_range error {er_err[0]:.3f} m, baseline {base_err[0]:.3f} m")
    assert len(er_err) == 1 and er_err[0] <= 0.07 and not er_false
    (o,) = er.detect()
    assert o.shape == "rectangle" and o.length == pytest.approx(0.40, abs=0.03)
    assert base_err[0] > 0.1  # the centroid of the seen face: biased toward the robot


def test_no_false_obstacles_in_empty_room_with_pose_noise() -> None:
    world = empty_world()
    base, er = both(world.static)
    loop = [(0.7, 0.7), (4.3, 0.7), (4.3, 3.3), (0.7, 3.3), (0.7, 0.7)]
    drive(world, [base, er], loop, seed=6, sigma=(0.04, 0.04, 0.02))
    print(
        f"\nempty room: baseline {len(base.detect())} false obstacles, expected_range "
        f"{len(er.detect())}; {er.scans_skipped} scans skipped (turning)"
    )
    assert er.detect() == []
    assert removed_objects(er) == []
    assert er.scans_skipped > 0 and er.scans_integrated > 150


def test_ids_stable_and_obstacles_kept_out_of_view() -> None:
    world = empty_world().add_box(1.5, 2.2, 0.31, 0.40, 0.3).add_cylinder(3.0, 1.8, 0.1)
    er = make_detector("expected_range", world.static)
    drive(world, [er], [(0.8, 1.0), (2.2, 1.0)], seed=7)
    first = {o.id: (o.x, o.y) for o in er.detect()}
    again = {o.id: (o.x, o.y) for o in er.detect()}
    assert again == first and len(first) >= 1
    drive(world, [er], [(2.2, 1.0), (4.0, 1.0)], seed=8)
    later = {o.id: (o.x, o.y) for o in er.detect()}
    assert len(later) == 2
    for oid, (x, y) in first.items():  # same ids, at (nearly) the same places
        assert math.hypot(later[oid][0] - x, later[oid][1] - y) < 0.1
    # Drive away so that neither is in view any longer: both are kept, same ids.
    drive(world, [er], [(4.5, 3.5), (4.5, 3.6)], seed=9)
    assert {o.id for o in er.detect()} == set(later)


def test_removed_object_is_reported() -> None:
    # The map has a 0.3 m box at (2.5, 2.0); the world does not any more.
    static = room_map(mapped_boxes=[(2.35, 2.65, 1.85, 2.15)])
    world = World(static, room_walls())
    er = make_detector("expected_range", static)
    drive(world, [er], [(1.0, 1.0), (4.0, 1.0), (4.0, 3.0)], seed=10)
    removed = removed_objects(er)
    assert len(removed) == 1
    assert math.hypot(removed[0]["x"] - 2.5, removed[0]["y"] - 2.0) < 0.15
    assert er.detect() == []


def test_turning_scans_are_skipped_by_the_better_method_only() -> None:
    world = empty_world()
    base, er = both(world.static)
    ranges = lidar_scan(world, (2.0, 2.0, 0.0), np.random.default_rng(0))
    for det in (base, er):
        det.integrate((2.0, 2.0, 0.0), ranges, 0.0, INC, RANGE_MAX, angular_speed=1.0)
        det.integrate((2.0, 2.0, 0.0), ranges, 0.0, INC, RANGE_MAX, pose_std=0.5)
    assert base.scans_integrated == 2  # the original integrated everything
    assert er.scans_integrated == 0 and er.scans_skipped == 2


def test_map_alignment_removes_most_pose_error() -> None:
    world = empty_world()
    er = make_detector("expected_range", world.static)
    rng = np.random.default_rng(11)
    for truth in [(1.0, 1.2, 0.3), (3.5, 2.5, 2.0), (2.0, 3.0, -1.0)]:
        ranges = lidar_scan(world, truth, rng)
        est = (truth[0] + 0.05, truth[1] - 0.04, truth[2] + 0.03)
        er.integrate(est, ranges, 0.0, INC, RANGE_MAX)
        x, y, yaw = er.last_pose
        assert math.hypot(x - truth[0], y - truth[1]) < 0.01 and abs(yaw - truth[2]) < 0.005


# -- accuracy of both methods ---------------------------------------------------------------------

SCENES = {
    "route, 3 obstacles": (
        lambda: (
            empty_world()
            .add_box(1.5, 1.3, 0.31, 0.40, math.radians(20))
            .add_box(3.5, 2.8, 0.19, 0.25)
            .add_cylinder(2.6, 0.9, 0.10)
        ),
        [(0.7, 0.7), (4.3, 0.7), (4.3, 3.3), (0.7, 3.3), (0.7, 0.7)],
    ),
    "pass a box": (
        lambda: empty_world().add_box(2.5, 2.0, 0.31, 0.40, 0.3),
        [(1.0, 1.0), (4.0, 1.0)],
    ),
    "pass a small box": (
        lambda: empty_world().add_box(2.5, 2.0, 0.19, 0.25, 0.5),
        [(1.0, 1.2), (4.0, 1.2)],
    ),
    "cylinder, one side": (
        lambda: empty_world().add_cylinder(2.5, 2.0, 0.10),
        [(1.5, 1.0), (3.5, 1.0)],
    ),
    "box near a wall": (
        lambda: empty_world().add_box(2.5, 0.15 + 0.095, 0.25, 0.19),
        [(1.0, 1.0), (4.0, 1.0)],
    ),
    "box, one face": (
        lambda: empty_world().add_box(2.5, 2.0, 0.31, 0.40),
        [(2.4, 1.0), (2.6, 1.0), (2.4, 1.0), (2.6, 1.0), (2.4, 1.0)],
    ),
}


def test_accuracy_of_both_methods() -> None:
    totals = {"baseline": ([], 0), "expected_range": ([], 0)}
    n_true = 0
    lines = []
    for k, (name, (make, waypoints)) in enumerate(SCENES.items()):
        world = make()
        base, er = both(world.static)
        drive(world, [base, er], waypoints, seed=100 + k)
        n_true += len(world.truth)
        row = f"{name:20s}"
        for method, det in (("baseline", base), ("expected_range", er)):
            errors, false = match(det.detect(), world.truth)
            errs, fp = totals[method]
            totals[method] = (errs + errors, fp + len(false))
            row += (
                f" | {method}: {len(errors)}/{len(world.truth)} found, errors "
                + (", ".join(f"{e:.3f}" for e in errors) or "-")
                + f", {len(false)} false"
            )
        lines.append(row)
    summary = {}
    for method, (errs, fp) in totals.items():
        e = np.array(errs)
        summary[method] = (len(e), float(np.sqrt(np.mean(e**2))), float(e.max()), fp)
        lines.append(
            f"{method}: {len(e)}/{n_true} found, centroid RMSE {summary[method][1]:.3f} m, "
            f"worst {summary[method][2]:.3f} m, {fp} false obstacles"
        )
    print("\n" + "\n".join(lines))
    found, rmse, worst, fp = summary["expected_range"]
    assert found >= 0.95 * n_true and rmse <= 0.07 and worst <= 0.15 and fp == 0
    assert rmse < summary["baseline"][1]


# -- shapes, outlines, records, factory, timing ---------------------------------------------------


def test_shape_fits() -> None:
    rng = np.random.default_rng(12)
    a = rng.uniform(-1.2, 1.2, 200) - math.pi / 2  # the arc facing a sensor below
    arc = np.column_stack([2.0 + 0.1 * np.cos(a), 3.0 + 0.1 * np.sin(a)])
    cx, cy, r, _ = fit_circle(arc + rng.normal(0, 0.005, arc.shape))
    assert math.hypot(cx - 2.0, cy - 3.0) < 0.01 and r == pytest.approx(0.1, abs=0.01)
    # An L of a 0.4 x 0.3 box (the faces toward the sensor at (0, 0)) gives the whole box.
    u = rng.uniform(0, 1, 150)
    pts = np.vstack(
        [
            np.column_stack([1.0 + 0.4 * u, np.full(150, 1.0)]),
            np.column_stack([np.full(150, 1.0), 1.0 + 0.3 * u]),
        ]
    )
    fit = fit_rectangle(pts, np.zeros_like(pts))
    assert (fit.x, fit.y) == pytest.approx((1.2, 1.15), abs=0.01)
    assert (fit.width, fit.length) == pytest.approx((0.3, 0.4), abs=0.01)


def test_refine_outline_matches_a_square() -> None:
    static = room_map(3.0, 2.0)
    occ = np.zeros(static.grid.shape, bool)
    ix, iy = static.world_to_cell(1.4, 1.0)
    occ[iy : iy + 8, ix : ix + 8] = True  # a 0.4 m square
    occ[iy + 3, ix + 2] = False  # a hole the closing fills
    occ[iy - 3 : iy + 11, ix + 11] = True  # a mapped wall inside the 0.6 m square ...
    like = static.copy()
    like.grid[iy - 3 : iy + 11, ix + 11] = OCCUPIED  # ... left out of the outline
    x0, y0 = static.cell_to_world(ix, iy)
    centre = (x0 + 3.5 * RES, y0 + 3.5 * RES)
    for grid in (occ, _as_log_odds(static, occ)):
        poly = np.array(refine_outline(grid, like, centre, side=0.6))
        assert len(poly) >= 4
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        assert np.all(np.abs(lo - (x0, y0)) <= 2 * RES)
        assert np.all(np.abs(hi - (x0 + 7 * RES, y0 + 7 * RES)) <= 2 * RES)
    assert refine_outline(np.zeros_like(occ), static, centre) == []


def _as_log_odds(static: GridMap, occ: np.ndarray) -> LogOddsGrid:
    grid = LogOddsGrid(static)
    grid.log_odds[occ] = 1.0
    return grid


def test_record_is_json_and_factory_checks_its_arguments() -> None:
    o = DetectedObstacle(3, 1.23456, 2.0, 0.4, 0.3, 0.4, [(1.0, 2.0), (1.1, 2.0)], 12, 0.87, "blob")
    rec = json.loads(json.dumps(o.to_record()))
    assert set(rec) == {"id", "x", "y", "size", "outline", "scans", "confidence", "shape"}
    assert rec["x"] == pytest.approx(1.2346) and rec["outline"][1] == [1.1, 2.0]
    static = room_map(2.0, 2.0)
    assert isinstance(make_detector("baseline", static), BaselineDetector)
    assert isinstance(make_detector("expected_range", static), ExpectedRangeDetector)
    det = make_detector("baseline", static, dilation_radius_cells=3)
    assert det.params.dilation_radius_cells == 3
    with pytest.raises(ValueError, match="unknown"):
        make_detector("dbscan", static)
    with pytest.raises(TypeError, match="no_such_param"):
        make_detector("expected_range", static, no_such_param=1)


def test_integrate_timing() -> None:
    world = empty_world().add_box(2.5, 2.0, 0.31, 0.40).add_cylinder(1.5, 2.5, 0.1)
    rng = np.random.default_rng(13)
    poses = [pose for pose, _ in route([(0.8, 0.8), (4.2, 0.8), (4.2, 3.2)])][:80]
    scans = [lidar_scan(world, p, rng) for p in poses]
    report = []
    for name, det in (
        ("LogOddsGrid", LogOddsGrid(world.static)),
        ("baseline", make_detector("baseline", world.static)),
        ("expected_range", make_detector("expected_range", world.static)),
    ):
        wall, cpu = time.perf_counter(), time.process_time()
        for p, r in zip(poses, scans, strict=True):
            det.integrate(p, r, 0.0, INC, RANGE_MAX)
        n = len(poses)
        wall_ms = (time.perf_counter() - wall) / n * 1e3
        cpu_ms = (time.process_time() - cpu) / n * 1e3
        report.append(f"{name}: {cpu_ms:.2f} ms CPU ({wall_ms:.2f} ms wall) per 360-beam scan")
        assert cpu_ms < 5.0, report[-1]
    print("\n" + "\n".join(report))


def _square(cx: float, cy: float, half: float, oid: int = 0) -> DetectedObstacle:
    outline = [(cx - half, cy - half), (cx + half, cy - half), (cx + half, cy + half)]
    outline.append((cx - half, cy + half))
    side = 2 * half
    return DetectedObstacle(oid, cx, cy, side, side, side, outline, 10, 1.0, "rectangle")


def test_overlap_share_is_over_the_smaller_outline() -> None:
    from eva_missions.perception.expected_range import overlap_share

    big, small = _square(0.0, 0.0, 0.2), _square(0.15, 0.0, 0.1)
    assert overlap_share(big, big) == pytest.approx(1.0)
    assert overlap_share(big, small) == pytest.approx(0.75, abs=1e-3)  # 3/4 of the small one
    assert overlap_share(small, big) == pytest.approx(0.75, abs=1e-3)
    assert overlap_share(big, _square(1.0, 0.0, 0.2)) == 0.0
    # A cylinder 5 mm from a box: their outlines do not overlap at all.
    assert overlap_share(_square(0.0, 0.0, 0.1), _square(0.205, 0.0, 0.1)) == 0.0


def test_a_kept_obstacle_that_overlaps_one_detected_now_is_absorbed() -> None:
    er = make_detector("expected_range", room_map())
    kept = _square(2.0, 2.0, 0.1, oid=1)
    er._track_cells[1] = np.array([0])
    er.new_hits.reshape(-1)[0] = 10  # its cell: evidence, and no beam went through it
    none_reported = np.zeros(er.static.width * er.static.height, dtype=bool)
    assert er._stale(kept, none_reported, [_square(2.05, 2.0, 0.15)])
    assert not er._stale(kept, none_reported, [_square(2.5, 2.0, 0.15)])


def test_an_obstacle_that_went_away_is_dropped_once_beams_pass_where_it_was() -> None:
    world = empty_world().add_box(2.5, 2.0, 0.2, 0.2)
    er = make_detector("expected_range", world.static)
    drive(world, [er], [(1.5, 1.0), (2.0, 1.0)], seed=11)
    assert len(er.detect()) == 1  # found, from a short look
    gone = World(world.static, room_walls())  # the object is taken away
    drive(gone, [er], [(2.0, 1.0), (3.5, 1.0)], seed=12)
    assert er.detect() == []
