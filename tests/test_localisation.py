"""Tests of the Monte Carlo localisation (sim_backend/localisation.py) on the vg12 map.

Synthetic LiDAR scans come from a small vectorised ray caster in this file (OCCUPIED and
UNKNOWN cells stop a beam, like the simulator); the robot drives waypoint routes whose
segments were checked to keep ~0.25 m from anything solid, with an odometry that drifts
(rot1-trans-rot2 noise on the true motion plus a 2 % wheel-scale error).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pytest

from eva_missions.geometry import wrap_angle
from eva_missions.gridmap import FREE, OCCUPIED, GridMap
from sim_backend.localisation import MclParams, ParticleFilter

MAP_YAML = Path(__file__).resolve().parents[1] / "worlds" / "vg12" / "map.yaml"
ANGLE_INC = math.radians(1.0)
RANGE_MAX = 3.5
RANGE_MIN = 0.12
ODOM_ALPHAS = (0.02, 0.02, 0.02, 0.02)
ODOM_SCALE = 1.02  # odometry reports 2 % more travel than the wheels really made

# Free routes on vg12 (every pose >= 0.24 m from OCCUPIED/UNKNOWN, see test_routes_are_free).
TRACK_ROUTE = [(0.0, 0.0), (0.5, -0.9), (2.75, -0.8), (2.5, -1.8), (1.0, -2.3),
               (0.6, -1.2), (0.6, 0.4), (3.5, 0.25), (4.8, -1.0), (4.0, -2.35)]  # fmt: skip
KIDNAP_BEFORE = [(0.0, 0.0), (0.5, -0.9), (1.0, -2.3)]
# The robot is carried from (1.0, -2.3) to (2.6, -1.1): 2.0 m away, the filter not told.
KIDNAP_AFTER = [(2.6, -1.1), (1.2, -1.2), (0.6, -0.5), (0.6, 0.4), (3.5, 0.25), (4.8, -1.0)]
KIDNAP_MAX_UPDATES = 150
# Unmapped 0.5 m boxes (obstacles placed at checkpoints) beside TRACK_ROUTE, 0.1-0.3 m off it.
BOXES = [(1.8, -1.45), (3.9, -1.6), (5.0, -0.2)]
BOX_HALF = 0.25


@pytest.fixture(scope="module")
def vg12() -> GridMap:
    return GridMap.load(MAP_YAML)


# ------------------------------------------------------------------ simulation helpers
def cast_scan(grid_map: GridMap, pose, rng: np.random.Generator, step: float = 0.02) -> np.ndarray:
    """360-beam scan (angle_min 0, 1 degree apart) with 0.01 m noise; inf = no return."""
    angles = pose[2] + np.arange(360) * ANGLE_INC
    s = np.arange(step, RANGE_MAX + step, step)
    xs = pose[0] + np.cos(angles)[:, None] * s
    ys = pose[1] + np.sin(angles)[:, None] * s
    ix, iy = grid_map.world_to_cell(xs, ys)
    inside = grid_map.in_bounds(ix, iy)
    solid = ~inside
    solid[inside] = grid_map.grid[iy[inside], ix[inside]] != FREE
    hit = solid.any(axis=1)
    ranges = s[solid.argmax(axis=1)] - step / 2 + rng.normal(0.0, 0.01, angles.size)
    ranges[~hit | (ranges >= RANGE_MAX)] = np.inf
    return ranges


def drive(waypoints, yaw0: float = 0.0, step: float = 0.025, turn: float = 0.05) -> list:
    """True poses: turn on the spot towards each waypoint, then drive straight to it."""
    poses = [(waypoints[0][0], waypoints[0][1], yaw0)]
    for bx, by in waypoints[1:]:
        x, y, yaw = poses[-1]
        heading = math.atan2(by - y, bx - x)
        dyaw = float(wrap_angle(heading - yaw))
        n_turn = int(abs(dyaw) // turn) + 1
        poses += [(x, y, float(wrap_angle(yaw + dyaw * k / n_turn))) for k in range(1, n_turn + 1)]
        n = max(1, round(math.hypot(bx - x, by - y) / step))
        poses += [(x + (bx - x) * k / n, y + (by - y) * k / n, heading) for k in range(1, n + 1)]
    return poses


def drifting_odometry(odom, before, after, rng: np.random.Generator):
    """Odometry after the true motion before -> after, as rot1-trans-rot2 with noise."""
    dx, dy = after[0] - before[0], after[1] - before[1]
    trans = math.hypot(dx, dy)
    rot1 = float(wrap_angle(math.atan2(dy, dx) - before[2])) if trans > 1e-9 else 0.0
    rot2 = float(wrap_angle(after[2] - before[2] - rot1))
    a1, a2, a3, a4 = ODOM_ALPHAS
    std = np.sqrt([a1 * rot1**2 + a2 * trans**2, a3 * trans**2 + a4 * (rot1**2 + rot2**2),
                   a1 * rot2**2 + a2 * trans**2])  # fmt: skip
    rot1, trans, rot2 = np.array([rot1, ODOM_SCALE * trans, rot2]) + rng.normal(0.0, std)
    heading = odom[2] + rot1
    return (odom[0] + trans * math.cos(heading), odom[1] + trans * math.sin(heading),
            float(wrap_angle(heading + rot2)))  # fmt: skip


@dataclass
class Run:
    errors: list = field(default_factory=list)  # estimate vs truth (m) after every call
    odom_errors: list = field(default_factory=list)  # odometry vs truth (m)
    updates: list = field(default_factory=list)  # sensor-update count after every call
    diverged: list = field(default_factory=list)
    update_times: list = field(default_factory=list)  # s, calls that ran a sensor update


def simulate(pf: ParticleFilter, grid_map: GridMap, legs, seed: int) -> Run:
    """Drive the legs (lists of true poses); between legs the robot is teleported."""
    rng = np.random.default_rng(seed)
    run, odom, prev, n_updates = Run(), legs[0][0], None, 0
    for leg in legs:
        for k, truth in enumerate(leg):
            if prev is not None and k > 0:  # a teleport moves the truth, not the odometry
                odom = drifting_odometry(odom, prev, truth, rng)
            prev = truth
            ranges = cast_scan(grid_map, truth, rng)
            t0 = time.perf_counter()
            ran = pf.update(odom, ranges, 0.0, ANGLE_INC, RANGE_MAX)
            if ran:
                run.update_times.append(time.perf_counter() - t0)
                n_updates += 1
            (x, y, _), _ = pf.estimate()
            run.errors.append(math.hypot(x - truth[0], y - truth[1]))
            run.odom_errors.append(math.hypot(odom[0] - truth[0], odom[1] - truth[1]))
            run.updates.append(n_updates)
            run.diverged.append(pf.diverged)
    return run


@pytest.fixture(scope="module")
def tracking_run(vg12) -> Run:
    truth = drive(TRACK_ROUTE)
    pf = ParticleFilter(vg12, MclParams(), np.random.default_rng(11))
    pf.initialise(truth[0])
    return simulate(pf, vg12, [truth], seed=1)


def with_boxes(vg12: GridMap) -> GridMap:
    """vg12 with BOXES in it: the world the scans are cast in, not the filter's map."""
    world = vg12.copy()
    for cx, cy in BOXES:
        ix, iy = world.world_to_cell([cx - BOX_HALF, cx + BOX_HALF], [cy - BOX_HALF, cy + BOX_HALF])
        world.grid[iy[0] : iy[1] + 1, ix[0] : ix[1] + 1] = OCCUPIED
    return world


@pytest.fixture(scope="module")
def boxes_run(vg12) -> Run:
    """TRACK_ROUTE with the scans cast in a world that has BOXES; the filter's map has not."""
    world = with_boxes(vg12)
    truth = drive(TRACK_ROUTE)
    pf = ParticleFilter(vg12, MclParams(), np.random.default_rng(18))
    pf.initialise(truth[0])
    return simulate(pf, world, [truth], seed=3)


@pytest.fixture(scope="module")
def kidnap_run(vg12) -> tuple[Run, int]:
    before = drive(KIDNAP_BEFORE)
    after = drive(KIDNAP_AFTER, yaw0=before[-1][2] + 1.0)  # carried and turned by 1 rad
    pf = ParticleFilter(vg12, MclParams(), np.random.default_rng(12))
    pf.initialise(before[0])
    return simulate(pf, vg12, [before, after], seed=2), len(before)


# ------------------------------------------------------------------------------- tests
def test_routes_are_free(vg12):
    solid = (vg12.grid != FREE).astype(np.uint8)
    clearance = cv2.distanceTransform(1 - solid, cv2.DIST_L2, 5) * vg12.resolution
    for route in (TRACK_ROUTE, KIDNAP_BEFORE, KIDNAP_AFTER):
        for x, y, _ in drive(route):
            ix, iy = vg12.world_to_cell(x, y)
            assert clearance[iy, ix] >= 0.24, (x, y)


def test_tracking_rmse_along_route(tracking_run):
    errors = np.array(tracking_run.errors)
    rmse, worst = float(np.sqrt(np.mean(errors**2))), float(errors.max())
    times_ms = 1e3 * np.array(tracking_run.update_times)
    print(f"tracking: {errors.size} calls, {len(times_ms)} sensor updates, RMSE {rmse:.4f} m, "
          f"worst {worst:.4f} m, odometry worst {max(tracking_run.odom_errors):.3f} m, "
          f"update median {np.median(times_ms):.2f} ms")  # fmt: skip
    assert rmse <= 0.05
    assert worst <= 0.15
    # The odometry really drifts, so echoing it would fail the bounds above.
    assert max(tracking_run.odom_errors) > 0.3
    assert not any(tracking_run.diverged)


def test_unmapped_obstacles_do_not_derail_tracking(boxes_run):
    errors = np.array(boxes_run.errors)
    rmse, worst = float(np.sqrt(np.mean(errors**2))), float(errors.max())
    print(f"unmapped boxes: RMSE {rmse:.4f} m, worst {worst:.4f} m")
    assert rmse <= 0.05
    assert worst <= 0.2
    assert not any(boxes_run.diverged)


def test_motion_triggered_updates_along_route(tracking_run):
    # Steps are 0.025 m / 0.05 rad and the triggers 0.05 m / 0.1 rad: about every 2nd call.
    n_calls, n_updates = len(tracking_run.errors), tracking_run.updates[-1]
    assert 0.3 * n_calls < n_updates < 0.6 * n_calls


def test_kidnapped_robot_recovers(kidnap_run):
    run, kidnap_at = kidnap_run
    errors, updates = np.array(run.errors), np.array(run.updates)
    assert errors[:kidnap_at].max() < 0.15  # tracked well before the kidnap
    assert errors[kidnap_at] > 1.5  # the filter was not told
    since = updates[kidnap_at:] - updates[kidnap_at - 1]
    good = errors[kidnap_at:] < 0.2
    # Recovered: from some call on, every estimate is within 0.2 m of the truth.
    stays_good = np.flatnonzero(~good)
    first_good = stays_good[-1] + 1 if stays_good.size else 0
    assert first_good < good.size - 20, "never settled back within 0.2 m"
    recovered_after = int(since[first_good])
    print(f"kidnap: recovered after {recovered_after} sensor updates; "
          f"final error {errors[-1]:.3f} m")  # fmt: skip
    assert recovered_after <= KIDNAP_MAX_UPDATES
    assert any(run.diverged[kidnap_at : kidnap_at + first_good + 1])
    assert not any(run.diverged[:kidnap_at])
    assert not run.diverged[-1]


def test_initialise_global_only_free_cells(vg12):
    pf = ParticleFilter(vg12, MclParams(n_particles=5000), np.random.default_rng(3))
    pf.initialise_global()
    p = pf.particles
    ix, iy = vg12.world_to_cell(p[:, 0], p[:, 1])
    assert vg12.in_bounds(ix, iy).all()
    assert (vg12.grid[iy, ix] == FREE).all()
    # Spread over the whole known area, with yaw uniform: a lost filter.
    xmin, xmax, ymin, ymax = vg12.known_bounds()
    assert p[:, 0].min() < xmin + 0.5 and p[:, 0].max() > xmax - 0.5
    assert p[:, 1].min() < ymin + 0.5 and p[:, 1].max() > ymax - 0.5
    assert abs(np.mean(np.exp(1j * p[:, 2]))) < 0.05
    assert pf.diverged


def test_global_localisation_converges(vg12):
    truth = drive(TRACK_ROUTE[:5])
    pf = ParticleFilter(vg12, MclParams(), np.random.default_rng(703))
    pf.initialise_global()
    run = simulate(pf, vg12, [truth], seed=3)
    errors, updates = np.array(run.errors), np.array(run.updates)
    off = np.flatnonzero(errors >= 0.2)
    settled = off[-1] + 1 if off.size else 0
    assert settled < errors.size - 100, "never settled within 0.2 m"
    print(f"global localisation: settled after {updates[settled]} sensor updates")
    # Without the fit floor (plain w_slow / w_fast) this run needs ~270 updates.
    assert updates[settled] <= 100
    assert run.diverged[0] and not run.diverged[-1]


def test_update_time_500_particles_60_beams(vg12):
    params = MclParams(n_particles=500, beams_used=60)
    pf = ParticleFilter(vg12, params, np.random.default_rng(4))
    pf.initialise((0.0, 0.0, 0.0))
    ranges = cast_scan(vg12, (0.0, 0.0, 0.0), np.random.default_rng(5))
    times = []
    for k in range(60):
        odom = (0.06 * (k % 2), 0.0, 0.0)  # back and forth: every call triggers an update
        t0 = time.process_time()
        assert pf.update(odom, ranges, 0.0, ANGLE_INC, RANGE_MAX)
        times.append(time.process_time() - t0)
    # CPU time, best of 60: a regression guard a busy machine cannot trip (the figures
    # are benchmarks/navigation.py's)
    assert 1e3 * min(times) < 5.0


def test_small_motions_do_not_trigger_and_estimate_follows_odometry(vg12):
    pf = ParticleFilter(vg12, MclParams(), np.random.default_rng(6))
    pf.initialise((0.0, 0.0, 0.0), std=(0.01, 0.01, 0.01))
    ranges = cast_scan(vg12, (0.0, 0.0, 0.0), np.random.default_rng(7))
    assert pf.update((5.0, 5.0, 1.0), ranges, 0.0, ANGLE_INC, RANGE_MAX)  # first call: reference
    before = pf.particles.copy()
    (x0, y0, yaw0), _ = pf.estimate()
    # Odometry frame is rotated 1 rad from the map; 0.03 m forward is below update_min_d.
    odom = (5.0 + 0.03 * math.cos(1.0), 5.0 + 0.03 * math.sin(1.0), 1.0)
    assert not pf.update(odom, ranges, 0.0, ANGLE_INC, RANGE_MAX)
    np.testing.assert_array_equal(pf.particles, before)
    (x1, y1, yaw1), _ = pf.estimate()  # the pending motion is composed onto the estimate
    assert x1 - x0 == pytest.approx(0.03 * math.cos(yaw0), abs=1e-9)
    assert y1 - y0 == pytest.approx(0.03 * math.sin(yaw0), abs=1e-9)
    # Past the threshold without a scan: the particles move, but no sensor update ran.
    odom = (5.0 + 0.06 * math.cos(1.0), 5.0 + 0.06 * math.sin(1.0), 1.0)
    assert not pf.update(odom, None, 0.0, ANGLE_INC, RANGE_MAX)
    assert np.mean(pf.particles[:, 0] - before[:, 0]) == pytest.approx(0.06, abs=0.01)
    # Turning on the spot past update_min_a triggers a sensor update.
    odom = (odom[0], odom[1], 1.0 + 0.12)
    assert pf.update(odom, ranges, 0.0, ANGLE_INC, RANGE_MAX)


def test_motion_model_in_particle_frame_and_noise(vg12):
    exact = ParticleFilter(vg12, MclParams(alphas=(0.0, 0.0, 0.0, 0.0)), np.random.default_rng(8))
    exact.initialise((1.0, 0.0, math.pi / 2), std=(0.0, 0.0, 0.0))
    exact.update((0.0, 0.0, 0.0), None, 0.0, ANGLE_INC, RANGE_MAX)
    # Odometry: 1 m forward then a quarter turn left; the particle faces +y in the map.
    exact.update((1.0, 0.0, math.pi / 2), None, 0.0, ANGLE_INC, RANGE_MAX)
    x, y, yaw = exact.particles[0]
    assert (x, y) == pytest.approx((1.0, 1.0), abs=1e-9)
    assert abs(wrap_angle(yaw - math.pi)) < 1e-9

    noisy = ParticleFilter(vg12, MclParams(n_particles=4000), np.random.default_rng(9))
    noisy.initialise((0.0, 0.0, 0.0), std=(0.0, 0.0, 0.0))
    noisy.update((0.0, 0.0, 0.0), None, 0.0, ANGLE_INC, RANGE_MAX)
    noisy.update((1.0, 0.0, 0.0), None, 0.0, ANGLE_INC, RANGE_MAX)
    along = np.hypot(noisy.particles[:, 0], noisy.particles[:, 1])
    assert np.std(along) == pytest.approx(math.sqrt(0.02), rel=0.1)  # sqrt(alpha3) * 1 m
    assert np.std(noisy.particles[:, 2]) == pytest.approx(math.sqrt(2 * 0.02), rel=0.1)


def test_scan_without_returns_is_no_sensor_update(vg12):
    pf = ParticleFilter(vg12, MclParams(), np.random.default_rng(10))
    pf.initialise((0.0, 0.0, 0.0))
    no_return = np.full(360, np.inf)
    no_return[::7] = np.nan
    no_return[::11] = 0.05  # below range_min
    assert not pf.update((0.0, 0.0, 0.0), no_return, 0.0, ANGLE_INC, RANGE_MAX)
    np.testing.assert_array_equal(pf.weights, np.full(500, 1 / 500))


def test_particles_off_the_free_space_get_no_weight(vg12):
    truth = (2.0, -0.8, 0.0)  # just south of the long interior wall (y ~ -0.3 .. -0.45)
    pf = ParticleFilter(vg12, MclParams(), np.random.default_rng(13))
    pf.initialise((2.0, -0.4, 0.0), std=(0.2, 0.4, 0.0))
    ranges = cast_scan(vg12, truth, np.random.default_rng(14))
    assert pf.update((0.0, 0.0, 0.0), ranges, 0.0, ANGLE_INC, RANGE_MAX)
    p = pf.particles
    ix, iy = vg12.world_to_cell(p[:, 0], p[:, 1])
    off_free = vg12.grid[iy, ix] != FREE
    assert off_free.sum() > 50
    assert pf.weights[off_free].sum() < 1e-6


def test_estimate_uses_circular_mean_for_yaw(vg12):
    pf = ParticleFilter(vg12, MclParams(), np.random.default_rng(15))
    pf.initialise((0.0, 0.0, math.pi), std=(0.02, 0.02, 0.1))
    (x, y, yaw), cov = pf.estimate()
    assert abs(wrap_angle(yaw - math.pi)) < 0.02
    assert cov.shape == (3, 3)
    assert math.sqrt(cov[2, 2]) == pytest.approx(0.1, rel=0.15)
    assert pf.spread() == pytest.approx(0.02, rel=0.2)
    assert not pf.diverged


def test_deterministic_for_a_seed(vg12):
    truth = drive([(0.0, 0.0), (0.5, -0.9)])
    finals = []
    for _ in range(2):
        pf = ParticleFilter(vg12, MclParams(n_particles=200), np.random.default_rng(16))
        pf.initialise(truth[0])
        simulate(pf, vg12, [truth], seed=17)
        finals.append(pf.particles.copy())
    np.testing.assert_array_equal(finals[0], finals[1])


@pytest.mark.parametrize(
    "bad",
    [{"n_particles": 0}, {"sigma_hit": 0.0}, {"alphas": (0.1, 0.1, -0.1, 0.1)},
     {"z_hit": 0.0, "z_rand": 0.0}, {"recovery_alpha_slow": 0.5, "recovery_alpha_fast": 0.1}],
)  # fmt: skip
def test_invalid_params_rejected(bad):
    with pytest.raises(ValueError):
        MclParams(**bad)


def test_spread_is_the_largest_eigenvalue_of_the_xy_covariance() -> None:
    rng = np.random.default_rng(3)
    for _ in range(5):
        m = rng.normal(size=(3, 3))
        cov = m @ m.T
        pf = ParticleFilter.__new__(ParticleFilter)
        pf._stats = (np.zeros(3), cov)
        expected = float(np.sqrt(np.linalg.eigvalsh(cov[:2, :2])[-1]))
        assert pf.spread() == pytest.approx(expected, rel=1e-12)


def _with_caster(vg12, legs, seed: int, rng_seed: int, world: GridMap | None = None) -> Run:
    from sim_backend.lidar import GridCaster

    pf = ParticleFilter(
        vg12, MclParams(), np.random.default_rng(rng_seed), GridCaster.from_map(vg12)
    )
    pf.initialise(legs[0][0])
    return simulate(pf, world if world is not None else vg12, legs, seed=seed)


def test_beams_through_walls_stay_rare_when_tracking(vg12):
    truth = drive(TRACK_ROUTE)
    assert not any(_with_caster(vg12, [truth], seed=1, rng_seed=11).diverged)
    world = with_boxes(vg12)  # unmapped boxes only shorten beams
    assert not any(_with_caster(vg12, [truth], seed=3, rng_seed=18, world=world).diverged)
