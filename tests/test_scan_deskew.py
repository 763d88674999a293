"""De-skewing in the particle filter and the costmap: a rotating LiDAR's beams, taken one
after another while the robot turns, are moved into the frame of the scan's stamp before
they are used (sim_backend/scan_motion.py)."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
from test_lidar_model import QUIET, STANDARD

from benchmarks import fleet_response
from eva_missions.gridmap import FREE, OCCUPIED, GridMap
from sim_backend.lidar import Lidar, LidarConfig
from sim_backend.localisation import ParticleFilter
from sim_backend.scan_motion import ScanMotion
from sim_backend.simulator import Simulation
from sim_backend.world import load_world

# The datasheet LDS-01 with every error source off but the turning head.
SWEEPING = replace(QUIET, sweep=STANDARD.sweep)


def box_room() -> GridMap:
    """A 6 m x 4 m room with a pillar off-centre, so that a rotated scan cannot fit."""
    grid = np.full((80, 120), FREE, dtype=np.int8)
    grid[[0, -1], :] = OCCUPIED
    grid[:, [0, -1]] = OCCUPIED
    grid[50:60, 80:86] = OCCUPIED
    return GridMap(grid, 0.05, (-3.0, -2.0))


def first_fit(
    static: GridMap, ranges: np.ndarray, lidar: Lidar, motion: ScanMotion | None
) -> float:
    """The filter's fit of one scan, every particle at the true pose."""
    pf = ParticleFilter(static, rng=np.random.default_rng(0))
    pf.initialise((0.0, 0.0, 0.0), std=(1e-9, 1e-9, 1e-9))
    ran = pf.update(
        (0.0, 0.0, 0.0),
        ranges,
        float(lidar.angle_min),
        float(lidar.angle_increment),
        lidar.config.range_max,
        motion,
    )
    assert ran
    return pf.fit


def test_beam_frames_run_the_twist_backwards_as_the_scan_was_taken() -> None:
    motion = ScanMotion(np.array([0.0, -0.1, -0.2]), v=0.2, w=1.5)
    x, y, yaw = motion.beam_frames(np.array([0, 1, 2]))
    assert np.allclose(yaw, [0.0, -0.15, -0.3])
    # on the arc of radius v / w about (0, v / w), behind the stamped pose
    assert x[0] == 0.0 and y[0] == 0.0
    assert x[2] < x[1] < 0.0 and y[2] > y[1] > 0.0
    radius = 0.2 / 1.5
    assert np.allclose(np.hypot(x, y - radius), radius)
    straight = ScanMotion(np.array([-0.1]), v=0.3, w=0.0).beam_frames(np.array([0]))
    assert np.allclose(np.ravel(straight), [-0.03, 0.0, 0.0])


def test_a_scan_taken_while_turning_fits_the_map_once_de_skewed() -> None:
    static = box_room()
    lidar = Lidar(static, config=SWEEPING, rng=0)
    still = lidar.scan((0.0, 0.0, 0.0))
    turning = lidar.scan((0.0, 0.0, 0.0), velocity=(0.1, 1.5))  # the controller's top turn rate
    times = lidar.beam_times()
    assert times is not None and times[0] < 0 and math.isclose(times[-1], -0.2)
    fit_still = first_fit(static, still, lidar, None)
    fit_skewed = first_fit(static, turning, lidar, None)
    fit_deskewed = first_fit(static, turning, lidar, ScanMotion(times, 0.1, 1.5))
    assert fit_still > 0.9
    assert fit_skewed < fit_still - 0.15  # the smear of 0.3 rad over one scan
    assert abs(fit_deskewed - fit_still) < 0.02


def test_an_instant_scanner_has_no_beam_times() -> None:
    assert Lidar(box_room(), config=replace(SWEEPING, sweep=0.0), rng=0).beam_times() is None
    assert Lidar(box_room(), config=LidarConfig.preset("ideal"), rng=0).beam_times() is None


def deck_robot(folder: Path) -> Simulation:
    """The fleet benchmark's deck of look-alike aisles, one robot at (18, 15) facing east;
    seed [0, 1] is the unit whose skewed scans pulled the estimate off in a turn."""
    folder.mkdir()
    fleet_response.write_deck(folder)
    (folder / "world.yaml").write_text(
        "version: 1\nname: deck\nmap: map.yaml\nrobot: {start: [18.0, 15.0, 0.0]}\n"
    )
    return Simulation(load_world(str(folder / "world.yaml")), seed=[0, 1])


def _turn_errors(tmp_path: Path, deskew: bool) -> list[float]:
    """Pose errors of a robot that turns from east to south in a hall of look-alike
    aisles (the fleet benchmark's deck) and drives 1 m, one per 0.5 s."""
    sim = deck_robot(tmp_path)
    if not deskew:
        sim._beam_times = None  # the filter as it was: every beam from the stamped pose
    sim.send_goal("g", "navigate", {"pose": [18.0, 14.0, -1.57]})
    errors = []
    for _ in range(20):
        sim.step(0.5)
        (x, y, _), (ex, ey, _) = sim.body.pose, sim.estimated_pose
        errors.append(math.hypot(x - ex, y - ey))
    return errors


def test_turning_in_place_keeps_the_estimate_on_the_robot(tmp_path: Path) -> None:
    # Seed [0, 1] is the unit whose skewed scans pulled the estimate 0.13 m off in this
    # turn, and in the fleet let an injected particle 12 m away take over.
    with_deskew = _turn_errors(tmp_path / "a", deskew=True)
    without = _turn_errors(tmp_path / "b", deskew=False)
    assert max(with_deskew) < 0.05, with_deskew
    assert max(without) > 0.08, without  # the test shows what de-skewing mends


def test_heading_skew_is_the_frames_heading_as_a_line() -> None:
    times = -(np.arange(360) + 1.0) / 360 * 0.2
    motion = ScanMotion(times, v=0.1, w=-1.2)
    offset, per_beam = motion.heading_skew(360)
    _, _, yaw = motion.beam_frames(np.arange(360))
    assert np.allclose(offset + per_beam * np.arange(360), yaw)


def _phantom_cells(tmp_path: Path, deskew: bool) -> int:
    """Most cells the costmap marked, at any moment, that the map does not explain: every
    obstacle of this world is on its map, so each is a phantom. The robot turns from
    east to south on the deck and drives 1 m."""
    sim = deck_robot(tmp_path)
    if not deskew:  # the costmap as it was: every beam from the stamped pose
        update = sim.navigator.update_scan
        sim.navigator.update_scan = lambda pose, *scan: update(pose, *scan[:4])  # type: ignore[method-assign]
    sim.send_goal("g", "navigate", {"pose": [18.0, 14.0, -1.57]})
    peak = 0
    for _ in range(100):
        sim.step(0.1)
        peak = max(peak, int(sim.navigator.costmap.dynamic.sum()))
    assert sim.goals["g"].status == "succeeded"
    return peak


def test_a_turn_leaves_no_phantom_obstacles_in_the_costmap(tmp_path: Path) -> None:
    assert _phantom_cells(tmp_path / "a", deskew=True) == 0
    assert _phantom_cells(tmp_path / "b", deskew=False) > 20  # what de-skewing mends
