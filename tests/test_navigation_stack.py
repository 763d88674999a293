"""Navigation stack: costmap, planner, controller and Navigator, driven closed loop.

The robot is a kinematic unicycle integrated in the test (dt = 0.05 s) with a perfect
pose; collisions are judged by the exact footprint overlap of a costmap holding only
the true world (static map plus any test obstacle), never by inflation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from eva_missions.gridmap import FREE, OCCUPIED, UNKNOWN, GridMap
from eva_missions.robot import WAFFLE_PI
from sim_backend.corridors import s_corridor
from sim_backend.costmap import INSCRIBED, LETHAL, NO_INFORMATION, Costmap
from sim_backend.navigation import Navigator, NavParams, NavStep
from sim_backend.planner import check_goal, path_length, plan

VG12 = Path(__file__).resolve().parents[1] / "worlds" / "vg12" / "map.yaml"
ROUTE = [
    (1.0, -2.3),
    (2.75, -0.8),
    (0.0, 0.0),
    (3.5, 0.25),
    (4.0, -2.35),
    (4.8, -1.0),
    (-0.5, 2.4),
    (0.0, 0.0),
]
DT = 0.05
SCAN_EVERY = 4  # 5 Hz LiDAR at 20 Hz control


@pytest.fixture(scope="module")
def vg12() -> GridMap:
    return GridMap.load(VG12)


@pytest.fixture(scope="module")
def vg12_truth(vg12: GridMap) -> Costmap:
    return Costmap(vg12)


# -- helpers -----------------------------------------------------------------------------
def with_box(grid_map: GridMap, centre: tuple[float, float], size: tuple[float, float]) -> GridMap:
    """A copy of the map with an axis-aligned box of OCCUPIED cells (cell centres inside)."""
    world = grid_map.copy()
    xs, ys = world.cell_to_world(np.arange(world.width), np.arange(world.height))
    in_x = np.abs(xs - centre[0]) < size[0] / 2
    in_y = np.abs(ys - centre[1]) < size[1] / 2
    world.grid[in_y[:, None] & in_x[None, :]] = OCCUPIED
    return world


def cast_scan(
    world: GridMap,
    pose: tuple[float, float, float],
    rng: np.random.Generator | None = None,
    noise: float = 0.0,
    range_max: float = 3.5,
) -> tuple[np.ndarray, float, float, float]:
    """A 360-beam LiDAR scan of a grid world (every non-FREE cell solid); inf = no return."""
    s = np.arange(0.01, range_max, 0.01, dtype=np.float32)
    angles = pose[2] + np.deg2rad(np.arange(360.0))
    fx = (pose[0] - world.origin[0]) / world.resolution
    fy = (pose[1] - world.origin[1]) / world.resolution
    ix = np.floor(fx + (np.cos(angles) / world.resolution).astype(np.float32)[:, None] * s)
    iy = np.floor(fy + (np.sin(angles) / world.resolution).astype(np.float32)[:, None] * s)
    ix, iy = ix.astype(int), iy.astype(int)
    inside = (ix >= 0) & (iy >= 0) & (ix < world.width) & (iy < world.height)
    solid = ~inside  # off the map is solid
    solid[inside] = world.grid[iy[inside], ix[inside]] != FREE
    ranges = np.where(solid.any(axis=1), s[solid.argmax(axis=1)], np.inf)
    if rng is not None and noise > 0:
        ranges = ranges + rng.normal(0.0, noise, ranges.shape)
    return ranges, 0.0, math.radians(1.0), range_max


@dataclass
class Run:
    final: NavStep
    pose: tuple[float, float, float]
    t: float
    collisions: int
    trajectory: list[tuple[float, float, float]] = field(default_factory=list)
    steps: list[NavStep] = field(default_factory=list)


Pose = tuple[float, float, float]


def integrate(pose: Pose, cmd: tuple[float, float]) -> Pose:
    x, y, yaw = pose
    v, w = cmd
    return (x + v * math.cos(yaw) * DT, y + v * math.sin(yaw) * DT, yaw + w * DT)


def drive(
    nav: Navigator,
    truth: Costmap,
    pose: tuple[float, float, float],
    t: float = 0.0,
    world: GridMap | None = None,
    rng: np.random.Generator | None = None,
    t_max: float = 120.0,
    moves: bool = True,
) -> Run:
    """Step an already started navigator until it ends; count true footprint collisions.

    With ``world``, a noisy scan of it is fed in at 5 Hz. ``moves=False`` is a robot whose
    wheels do not turn (the command is ignored).
    """
    trajectory, steps, collisions, k = [pose], [], 0, 0
    t_end = t + t_max
    while t < t_end:
        if world is not None and k % SCAN_EVERY == 0:
            nav.update_scan(pose, *cast_scan(world, pose, rng, 0.01))
        step = nav.step(pose, t, DT)
        steps.append(step)
        if step.status != "running":
            break
        assert abs(step.cmd[0]) <= WAFFLE_PI.max_linear + 1e-9
        assert abs(step.cmd[1]) <= WAFFLE_PI.max_angular + 1e-9
        if moves:
            pose = integrate(pose, step.cmd)
        t, k = t + DT, k + 1
        trajectory.append(pose)
        collisions += truth.footprint_collides(pose, dynamic=False)
    return Run(steps[-1], pose, t, collisions, trajectory, steps)


def yaw_error(a: float, b: float) -> float:
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


# -- costmap -----------------------------------------------------------------------------
def test_costmap_lethal_only_inside_inscribed_radius_and_gradient_centres() -> None:
    case = s_corridor(0.6)
    cm = Costmap(case.map)
    ix, _ = cm.world_to_cell(1.0, 0.0)
    column = cm.cost[:, ix].astype(int)
    free_rows = np.flatnonzero(case.map.grid[:, ix] == FREE)
    assert free_rows.size == 12  # 0.6 m at 0.05 m
    section = column[free_rows]
    # Lethal = closer than 0.153 m: 3 cells on each side, 6 cells of the 0.6 m stay open.
    assert (section >= LETHAL).sum() == 6 and (section < LETHAL).sum() == 6
    open_part = section[3:9]
    assert (open_part <= INSCRIBED).all()
    assert (np.diff(open_part[:3]) < 0).all() and (np.diff(open_part[3:]) > 0).all()
    assert cm.cost[case.map.grid == UNKNOWN].min() == NO_INFORMATION
    assert (cm.cost[case.map.grid == OCCUPIED] == LETHAL).all()
    assert cm.is_free(1.0, 0.0) and not cm.is_free(1.0, 0.28)


def test_footprint_collides_is_exact_at_the_edges() -> None:
    grid = np.zeros((40, 40), dtype=np.int8)
    grid[20, 20] = OCCUPIED  # cell [0.0, 0.05) x [0.0, 0.05) with origin (-1, -1)
    cm = Costmap(GridMap(grid, 0.05, (-1.0, -1.0)))
    hl, hw = WAFFLE_PI.length / 2, WAFFLE_PI.width / 2
    assert not cm.footprint_collides((-hl - 0.004, 0.025, 0.0))
    assert cm.footprint_collides((-hl + 0.004, 0.025, 0.0))
    assert not cm.footprint_collides((0.025, -hw - 0.004, 0.0))
    assert cm.footprint_collides((0.025, -hw + 0.004, 0.0))
    # Rotated 45 degrees: the front-left corner reaches circumscribed radius along x.
    r = WAFFLE_PI.circumscribed_radius
    corner_yaw = -math.atan2(hw, hl)  # puts the front-left corner on +x
    assert not cm.footprint_collides((-r - 0.004, 0.025, corner_yaw))
    assert cm.footprint_collides((-r + 0.004, 0.025, corner_yaw))
    assert not cm.footprint_collides((-0.8, 0.0, 0.0))
    assert cm.footprint_collides((-0.9, 0.0, 0.0))  # sticks off the map


def test_footprint_collides_agrees_with_dense_sampling() -> None:
    rng = np.random.default_rng(7)
    grid = np.where(rng.random((30, 30)) < 0.04, OCCUPIED, FREE).astype(np.int8)
    gm = GridMap(grid, 0.05, (0.0, 0.0))
    cm = Costmap(gm)
    hl, hw = WAFFLE_PI.length / 2, WAFFLE_PI.width / 2
    u, v = np.meshgrid(np.arange(-hl, hl, 0.002), np.arange(-hw, hw, 0.002))
    for _ in range(200):
        x, y, yaw = rng.uniform(0.3, 1.2), rng.uniform(0.3, 1.2), rng.uniform(-math.pi, math.pi)
        px = x + u * math.cos(yaw) - v * math.sin(yaw)
        py = y + u * math.sin(yaw) + v * math.cos(yaw)
        ix, iy = gm.world_to_cell(px, py)
        sampled = bool((grid[iy, ix] == OCCUPIED).any())
        # Sampling can only miss overlaps thinner than its 2 mm spacing.
        assert cm.footprint_collides((x, y, yaw)) or not sampled
        assert sampled or not cm.footprint_collides((x, y, yaw), padding=-0.003)


def test_a_mixed_pixel_neither_marks_nor_clears() -> None:
    """A return floating between an object's edge and the wall behind (the datasheet
    LiDAR's mixed pixel) is dropped; the object's own returns, its edge beam included,
    are marked. With the filter off the floating return is marked as an obstacle."""
    room = GridMap(np.full((200, 200), FREE, dtype=np.int8), 0.05, (-5.0, -5.0))
    inc = math.radians(1.0)
    ranges = np.full(41, 2.2)  # a far background 2.2 m away, beams -20..20 degrees
    ranges[:21] = 0.8  # an object in front, up to and including the beam at 0 degrees
    ranges[21] = 1.5  # the beam at +1 degree: a mixed pixel between the two
    args = (ranges, -math.radians(20.0), inc, 3.5)

    def marked_at(cm: Costmap, r: float, deg: float) -> bool:
        ix, iy = cm.world_to_cell(r * math.cos(math.radians(deg)), r * math.sin(math.radians(deg)))
        return bool(cm.dynamic[iy, ix])

    filtered, raw = Costmap(room), Costmap(room, veil_min_angle_deg=0.0)
    for cm in (filtered, raw):
        cm.update_from_scan((0.0, 0.0, 0.0), *args)
        assert marked_at(cm, 0.8, 0.0) and marked_at(cm, 0.8, -10.0)  # the object
    assert not marked_at(filtered, 1.5, 1.0)
    assert marked_at(raw, 1.5, 1.0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_narrow_corridor_is_passed_with_the_datasheet_lidar(seed: int) -> None:
    """The whole simulator (datasheet LiDAR, odometry errors, particle filter) through the
    0.6 m S corridor: mixed pixels at its turns once closed it in every run."""
    from benchmarks.corridors import run_one

    run = run_one(0.6, "standard", seed)
    assert run["success"], run
    assert run["collisions"] == 0 and run["goal_error_m"] <= 0.1


def test_scan_marks_box_and_clearing_never_erases_static(vg12: GridMap) -> None:
    cm = Costmap(vg12)
    static_cost = cm.cost.copy()
    world = with_box(vg12, (1.2, -0.9), (0.31, 0.40))
    box = (world.grid == OCCUPIED) & (vg12.grid != OCCUPIED)
    cm.update_from_scan((0.0, 0.0, 0.0), *cast_scan(world, (0.0, 0.0, 0.0)))
    assert (cm.dynamic & box).sum() >= 5
    assert not (cm.dynamic & ~box).any()  # wall returns are explained by the static map
    assert cm.cost_at(1.2, -0.9) == LETHAL and cm.cost_at(1.2, -0.9 + 0.35) > 0
    # The box goes away: the next scan clears it; static walls keep their cost.
    cm.update_from_scan((0.0, 0.0, 0.0), *cast_scan(vg12, (0.0, 0.0, 0.0)))
    assert not cm.dynamic.any()
    assert np.array_equal(cm.cost, static_cost)
    # No return (inf) clears only up to the raytrace range (3 m), never static walls.
    near, far = cm.world_to_cell(1.5, 0.3), cm.world_to_cell(3.3, 0.3)
    cm.mark_cells(np.array([near[0], far[0]]), np.array([near[1], far[1]]))
    ranges = np.full(360, np.inf)
    cm.update_from_scan((0.0, 0.3, 0.0), ranges, 0.0, math.radians(1.0), 3.5)
    assert not cm.dynamic[near[1], near[0]] and cm.dynamic[far[1], far[0]]
    assert (cm.cost[vg12.grid == OCCUPIED] == LETHAL).all()
    cm.clear_dynamic()
    assert not cm.dynamic.any() and np.array_equal(cm.cost, static_cost)


def test_scan_update_takes_under_3_ms_on_vg12(vg12: GridMap) -> None:
    cm = Costmap(vg12)
    world = with_box(vg12, (1.2, -0.9), (0.31, 0.40))
    rng = np.random.default_rng(0)
    poses = [(0.0, 0.0, 0.0), (1.0, -1.6, 0.5), (2.0, -1.5, 1.0), (2.7, -0.8, 0.0), (0.5, 0.2, 3.0)]
    scans = [(p, cast_scan(world, p, rng, 0.01)) for p in poses * 6]
    times = []
    for pose, scan in scans:
        t0 = time.process_time()
        cm.update_from_scan(pose, *scan)
        times.append(time.process_time() - t0)
    # CPU time, best of 30: a guard against an order-of-magnitude regression that a busy
    # machine cannot trip; the figures are benchmarks/navigation.py's
    assert min(times) < 3e-3, f"fastest scan update {min(times) * 1e3:.2f} ms CPU"


# -- planner -----------------------------------------------------------------------------
def test_plan_on_vg12_is_fast_and_footprint_free(vg12: GridMap, vg12_truth: Costmap) -> None:
    times, path = [], None
    for _ in range(5):
        t0 = time.process_time()
        path = plan(vg12_truth, (0.0, 0.0), (4.8, -1.0))
        times.append(time.process_time() - t0)
    assert path is not None
    # CPU time, best of 5 (a regression guard; the figures are benchmarks/navigation.py's)
    assert min(times) < 0.05, f"plan took {min(times) * 1e3:.1f} ms CPU"
    assert np.allclose(path[0], (0.0, 0.0)) and np.allclose(path[-1], (4.8, -1.0))
    assert all(vg12_truth.is_free(x, y) for x, y in path)
    heading = np.arctan2(*np.gradient(path, axis=0)[:, ::-1].T)
    poses = np.column_stack([path, heading])
    assert not vg12_truth.footprints_collide(poses).any()
    # It goes round the fence (through the gap above it), not between the posts.
    assert path[:, 1].max() > 0.1 and 4.8 < path_length(path) < 7.0


def test_check_goal_rejects_walls_unknown_off_map_and_tight_spots(vg12_truth: Costmap) -> None:
    occupied = np.argwhere(vg12_truth.map.grid == OCCUPIED)[len(ROUTE) * 50]
    wall = vg12_truth.map.cell_to_world(occupied[1], occupied[0])
    for goal in (wall, (-5.0, 0.0), (25.0, 0.0), (math.nan, 0.0)):
        assert check_goal(vg12_truth, goal) == "invalid_goal"
    # A free cell too close to a wall for the robot to stand in.
    tight = np.argwhere((vg12_truth.map.grid == FREE) & (vg12_truth.static_cost == LETHAL))[0]
    tight_xy = vg12_truth.map.cell_to_world(tight[1], tight[0])
    assert check_goal(vg12_truth, tight_xy) == "invalid_goal"
    for goal in ROUTE:
        assert check_goal(vg12_truth, goal) is None


def ring_pocket(grid_map: GridMap) -> GridMap:
    """vg12 with a closed square wall around (4.5, -0.6): free inside, cut off from start."""
    world = grid_map.copy()
    (x0, x1), (y0, y1) = world.world_to_cell([3.9, 5.1], [-1.2, 0.0])
    world.grid[y0, x0 : x1 + 1] = world.grid[y1, x0 : x1 + 1] = OCCUPIED
    world.grid[y0 : y1 + 1, x0] = world.grid[y0 : y1 + 1, x1] = OCCUPIED
    return world


def test_plan_returns_none_for_an_enclosed_pocket(vg12: GridMap) -> None:
    cm = Costmap(ring_pocket(vg12))
    assert check_goal(cm, (4.5, -0.6)) is None
    assert plan(cm, (0.0, 0.0), (4.5, -0.6)) is None
    assert plan(cm, (4.4, -0.5), (4.6, -0.7)) is not None


# -- navigator on vg12 -------------------------------------------------------------------
def test_navigate_vg12_start_to_far_corner(vg12: GridMap, vg12_truth: Costmap) -> None:
    nav = Navigator(vg12)
    assert nav.start((4.8, -1.0, 0.0), 0.1, (0.0, 0.0, 0.0)) is None and nav.active
    run = drive(nav, vg12_truth, (0.0, 0.0, 0.0))
    assert run.final.status == "succeeded", run.final
    assert math.hypot(run.pose[0] - 4.8, run.pose[1] + 1.0) <= 0.1
    assert yaw_error(run.pose[2], 0.0) <= 0.1
    assert run.collisions == 0 and run.final.recoveries == 0 and not nav.active
    assert {s.phase for s in run.steps[:-1]} <= {"driving", "rotating"}
    remaining = [s.distance_remaining for s in run.steps]
    assert remaining[0] > 4.8 and remaining[-2] < 0.3


def test_navigate_vg12_inspection_route(vg12: GridMap, vg12_truth: Costmap) -> None:
    nav = Navigator(vg12)
    pose, t = (0.0, 0.0, 0.0), 0.0
    for i, (x, y) in enumerate(ROUTE):
        nxt = ROUTE[i + 1] if i + 1 < len(ROUTE) else None
        yaw = math.atan2(nxt[1] - y, nxt[0] - x) if nxt else None
        assert nav.start((x, y, yaw), 0.1, pose) is None
        run = drive(nav, vg12_truth, pose, t)
        pose, t = run.pose, run.t
        assert run.final.status == "succeeded", (i, run.final)
        assert math.hypot(pose[0] - x, pose[1] - y) <= 0.1, i
        assert yaw is None or yaw_error(pose[2], yaw) <= 0.1, i
        assert run.collisions == 0, i
    assert t < 200.0


def test_goal_in_wall_is_invalid_and_pocket_unreachable(vg12: GridMap) -> None:
    nav = Navigator(vg12)
    assert nav.start((2.0, -0.33, None), 0.1, (0.0, 0.0, 0.0)) == "invalid_goal"
    assert not nav.active and nav.step((0.0, 0.0, 0.0), 0.0, DT).status == "failed"
    assert nav.start((-5.0, 0.0, None), 0.1, (0.0, 0.0, 0.0)) == "invalid_goal"
    pocket = Navigator(ring_pocket(vg12))
    assert pocket.start((4.5, -0.6, None), 0.1, (0.0, 0.0, 0.0)) == "unreachable"
    step = pocket.step((0.0, 0.0, 0.0), 0.0, DT)
    assert step.status == "failed" and step.reason == "unreachable" and step.cmd == (0.0, 0.0)


def test_cancel_stops_at_once(vg12: GridMap) -> None:
    nav = Navigator(vg12)
    pose = (0.0, 0.0, 0.0)
    assert nav.start((2.75, -0.8, None), 0.1, pose) is None
    for k in range(40):
        step = nav.step(pose, k * DT, DT)
        pose = integrate(pose, step.cmd)
    assert step.cmd[0] > 0.0 and math.hypot(pose[0], pose[1]) > 0.1
    nav.cancel()
    step = nav.step(pose, 40 * DT, DT)
    assert step.cmd == (0.0, 0.0) and step.status == "canceled" and not nav.active


def test_box_seen_by_lidar_forces_a_detour(vg12: GridMap) -> None:
    start, goal = (0.0, 0.0, 0.0), (2.75, -0.8, None)
    direct = plan(Costmap(vg12), start[:2], goal[:2])
    assert direct is not None
    centre = tuple(direct[len(direct) // 2])
    world = with_box(vg12, centre, (0.31, 0.40))
    nav = Navigator(vg12)
    nav.update_scan(start, *cast_scan(world, start))
    assert nav.start(goal, 0.1, start) is None
    box_cells = np.argwhere((world.grid == OCCUPIED) & (vg12.grid != OCCUPIED))
    bx, by = world.cell_to_world(box_cells[:, 1], box_cells[:, 0])
    gap = np.hypot(nav.path[:, None, 0] - bx[None], nav.path[:, None, 1] - by[None]).min()
    assert gap > WAFFLE_PI.inscribed_radius + 0.025
    assert path_length(nav.path) > path_length(direct) + 0.1
    run = drive(nav, Costmap(world), start, world=world, rng=np.random.default_rng(1))
    assert run.final.status == "succeeded" and run.collisions == 0
    assert math.hypot(run.pose[0] - 2.75, run.pose[1] + 0.8) <= 0.1


# -- corridors ---------------------------------------------------------------------------
@pytest.mark.parametrize("width", [0.6, 0.7, 0.9])
def test_s_corridor_reached_without_collision(width: float) -> None:
    case = s_corridor(width)
    nav = Navigator(case.map)
    assert nav.start(case.goal, 0.1, case.start) is None
    run = drive(nav, Costmap(case.map), case.start, world=case.map, rng=np.random.default_rng(3))
    assert run.final.status == "succeeded", run.final
    assert math.hypot(run.pose[0] - case.goal[0], run.pose[1] - case.goal[1]) <= 0.1
    assert run.collisions == 0 and run.final.recoveries == 0
    assert run.t < 45.0  # 5.5 m of corridor: no dithering at the narrow turns
    assert not nav.costmap.dynamic.any()  # noisy wall returns never narrowed it


def test_corridor_maps_have_the_requested_width() -> None:
    for width in (0.6, 0.7, 0.9):
        case = s_corridor(width)
        ix, _ = case.map.world_to_cell(1.0, 0.0)
        _, iy = case.map.world_to_cell(2.0, 0.75)
        across_first = (case.map.grid[:, ix] == FREE).sum() * case.map.resolution
        across_middle = (case.map.grid[iy, :] == FREE).sum() * case.map.resolution
        assert across_first == pytest.approx(width) and across_middle == pytest.approx(width)
        assert case.map.is_free(*case.start[:2]) and case.map.is_free(*case.goal[:2])


# -- recoveries --------------------------------------------------------------------------
def test_blocked_corridor_fails_unreachable_after_recoveries() -> None:
    case = s_corridor(0.9)
    world = with_box(case.map, (2.0, 0.75), (1.2, 0.2))  # a wall across the middle leg
    params = NavParams(max_recoveries=3, wait_duration=1.0)
    nav = Navigator(case.map, params=params)
    assert nav.start(case.goal, 0.1, case.start) is None
    run = drive(nav, Costmap(world), case.start, world=world, rng=np.random.default_rng(4))
    assert run.final.status == "failed" and run.final.reason == "unreachable"
    assert run.final.recoveries == 3 and run.collisions == 0
    assert "recovery" in {s.phase for s in run.steps}


def test_goal_blocked_only_by_dynamic_layer_is_accepted_and_recovers_first() -> None:
    case = s_corridor(0.9)
    world = with_box(case.map, (2.0, 0.75), (1.2, 0.2))
    nav = Navigator(case.map)
    lookout = (2.0, 0.1, math.pi / 2)  # looking up the middle leg at the blocker
    nav.update_scan(lookout, *cast_scan(world, lookout))
    assert plan(nav.costmap, case.start[:2], case.goal[:2]) is None
    assert nav.start(case.goal, 0.1, case.start) is None and nav.active
    assert nav.path is None  # nothing to follow yet: a clear-costmap round is under way
    first = nav.step(case.start, 0.0, DT)
    assert first.recoveries == 1 and first.cmd == (0.0, 0.0) and first.status == "running"
    assert not nav.costmap.dynamic.any()  # the round cleared the costmap, then replanned
    assert nav.path is not None and first.phase == "driving"
    assert nav.step(case.start, DT, DT).cmd[0] > 0.0


def test_no_progress_runs_recoveries_then_fails_blocked(vg12: GridMap) -> None:
    params = NavParams(progress_timeout=2.0, max_recoveries=2, recovery_timeout=3.0)
    nav = Navigator(vg12, params=params)
    assert nav.start((2.75, -0.8, None), 0.1, (0.0, 0.0, 0.0)) is None
    run = drive(nav, Costmap(vg12), (0.0, 0.0, 0.0), moves=False, t_max=30.0)
    assert run.final.status == "failed" and run.final.reason == "blocked"
    assert run.final.recoveries == 2
    counts = [s.recoveries for s in run.steps]
    assert counts[int(1.9 / DT)] == 0 and counts[int(2.2 / DT)] == 1  # after 2 s still


def test_recovery_actions(vg12: GridMap) -> None:
    nav = Navigator(vg12)
    truth = Costmap(vg12)
    pose, t = (0.0, 0.0, 0.0), 0.0
    nav.recovery("spin", pose, t)
    run = drive(nav, truth, pose, t)
    assert run.final.status == "succeeded" and yaw_error(run.pose[2], math.pi / 2) < 0.1
    nav.recovery("back_up", run.pose, run.t)
    back = drive(nav, truth, run.pose, run.t)
    assert back.final.status == "succeeded"
    assert math.hypot(back.pose[0] - run.pose[0], back.pose[1] - run.pose[1]) == pytest.approx(
        0.2, abs=0.02
    )
    assert back.pose[1] < run.pose[1]  # facing +y, so backing up goes to -y
    nav.recovery("wait", back.pose, back.t)
    wait = drive(nav, truth, back.pose, back.t)
    assert wait.final.status == "succeeded" and wait.t - back.t == pytest.approx(5.0, abs=0.1)
    assert wait.pose == back.pose
    nav.costmap.mark_cells(np.array([230]), np.array([190]))
    nav.recovery("clear_costmap", wait.pose, wait.t)
    assert not nav.costmap.dynamic.any()
    assert nav.step(wait.pose, wait.t, DT).status == "succeeded"
    with pytest.raises(ValueError):
        nav.recovery("dance", pose, t)
