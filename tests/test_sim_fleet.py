"""Several robots in one world (issue 16, part 1): ``robots:`` in world files, one
simulator process serving every robot as its own backend, robots seen by each other's
LiDAR and avoided, robot-robot collisions counted in the truth file, ``srv/plan``.
"""

from __future__ import annotations

import json
import math
import re
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import ROOT, SimProcess, eva, write_world

from eva_missions import protocol
from eva_missions.backend import Backend
from eva_missions.transport.errors import BackendLost
from eva_missions.transport.session import free_loopback_endpoint, open_session
from sim_backend.fleet import Fleet
from sim_backend.footprint import overlap
from sim_backend.world import WorldError, load_world

FLEET = ROOT / "worlds" / "vg12_fleet" / "world.yaml"
VG12_MAP = ROOT / "worlds" / "vg12" / "map.yaml"
IN_A_WALL = (-1.525, 0.875)


def _world(tmp_path: Path, robots: str, extra: str = "") -> Path:
    return write_world(tmp_path, f"map: {VG12_MAP}\n{extra}robots:\n{robots}", map_from=None)


def _one_line(stderr: str) -> str:
    lines = [line for line in stderr.strip().splitlines() if line]
    assert len(lines) == 1 and "Traceback" not in stderr, stderr
    return lines[0]


# -- world files ----------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("body", "message"),
    [
        (
            "robot: {start: [0, 0, 0]}\nrobots:\n  - {name: a, start: [0, 0, 0]}\n",
            "'robot' and 'robots' together",
        ),
        ("robots: []\n", "'robots' must be a non-empty list"),
        ("robots: {a: 1}\n", "'robots' must be a non-empty list"),
        ("robots:\n  - 5\n", "robots[0] must be a mapping"),
        ("robots:\n  - {name: a, start: [0, 0, 0], speed: 2}\n", "robots[0]: unknown key 'speed'"),
        ("robots:\n  - {start: [0, 0, 0]}\n", "robots[0].name is required"),
        (
            "robots:\n  - {name: Alpha, start: [0, 0, 0]}\n",
            "robots[0].name: robot name 'Alpha' must be lower case",
        ),
        ("robots:\n  - {name: a}\n", "robots[0].start is required"),
        (
            "robots:\n  - {name: a, start: [0, 0, 0]}\n  - {name: a, start: [2, 0.3, 0]}\n",
            "robots[1].name 'a' is already robots[0]'s: names must be unique",
        ),
        (
            "robots:\n  - {name: a, start: [0, 0, 0]}\n  - {name: b, start: [-1.525, 0.875, 0]}\n",
            "robots[1].start (-1.525, 0.875) is not in free space of the map",
        ),
        (
            "robots:\n  - {name: a, start: [1, -1, 0]}\n  - {name: b, start: [1.2, -1, 1.0]}\n",
            "robots[1].start (1.2, -1): the robot would overlap robots[0] ('a') at its start",
        ),
        (
            "robots:\n  - {name: a, start: [0, 0]}\n  - {name: b, start: [2, 0.3], battery: 1.5}\n",
            "robots[1].battery must be a level between 0 and 1",
        ),
        (
            "robots:\n  - {name: a, start: [0, 0], dock: here}\n",
            "robots[0].dock must be [x, y, yaw]",
        ),
        ("robots:\n  - {name: a, start: [0, 'x', 0]}\n", "robots[0].start must be a number"),
    ],
)
def test_bad_robots_sections_are_one_line_errors(tmp_path: Path, body: str, message: str) -> None:
    path = write_world(tmp_path, f"map: {VG12_MAP}\n{body}", map_from=None)
    with pytest.raises(WorldError, match=re.escape(f"{path}: {message}")):
        load_world(path)


def test_fleet_world_and_single_robot_world(tmp_path: Path) -> None:
    world = load_world(FLEET)
    assert world.robot_names == ["alpha", "bravo", "charlie"]
    for a in world.robots:  # well apart: more than 3 m between any two
        for b in world.robots:
            assert a is b or math.dist(a.start[:2], b.start[:2]) > 3.0
    bravo = world.for_robot("bravo")
    assert bravo.start == (4.8, -0.3, 3.1416) and bravo.dock == (4.8, 0.3, 0.0)
    # a robot without a dock of its own uses the world's
    shared = load_world(
        _world(tmp_path, "  - {name: a, start: [0, 0, 0]}\n", "dock: [-0.5, 2.4]\n")
    )
    assert shared.for_robot("a").dock == (-0.5, 2.4, 0.0)
    with pytest.raises(WorldError, match="no robot 'zulu'"):
        world.for_robot("zulu")
    single = load_world(ROOT / "worlds" / "vg12")
    assert single.robots == [] and single.start == (0.0, 0.0, 0.0)


def test_the_command_line_refuses_bad_fleets_with_exit_2(tmp_path: Path) -> None:
    bad = _world(
        tmp_path / "bad", "  - {name: a, start: [0, 0, 0]}\n  - {name: a, start: [2, 0.3, 0]}\n"
    )
    cases = [
        (("--world", str(bad)), "robots[1].name 'a' is already robots[0]'s"),
        (("--world", str(FLEET), "--speed", "max"), "lockstep needs one robot; use --speed"),
        (("--world", str(FLEET), "--robots", "alpha,zulu"), "--robots: no robot 'zulu'"),
        (("--world", str(FLEET), "--robot", "zulu"), "--robot: no robot 'zulu'"),
        (("--world", str(FLEET), "--robot", "alpha", "--robots", "alpha"), "--robot and --robots"),
        (("--world", str(ROOT / "worlds" / "vg12"), "--robots", "a,b"), "has a single robot"),
    ]
    for args, message in cases:
        result = eva("sim", "--listen", free_loopback_endpoint(), *args, timeout=60)
        assert result.returncode == 2, (args, result.stderr)
        line = _one_line(result.stderr)
        assert line.startswith("eva sim: ") and message in line, line


# -- one process, three backends ------------------------------------------------------------
class FleetProcess(SimProcess):
    """``eva sim`` on a fleet world, writing its truth file on the way out."""

    def __init__(self, world: Path, truth: Path, *extra: str, speed: str = "5") -> None:
        super().__init__(world, speed, ("--truth", str(truth), *extra))
        self.truth = truth

    def stop(self) -> dict[str, Any]:
        """SIGTERM, wait, and read the truth file it wrote on the way out."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(20)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        stderr = self.process.stderr.read() if self.process.stderr else ""
        if self.process.stderr:
            self.process.stderr.close()
        assert self.process.returncode == 0, stderr
        return dict(json.loads(self.truth.read_text()))


@pytest.fixture
def fleet_process() -> Iterator[Any]:
    started: list[FleetProcess] = []

    def start(world: Path, truth: Path, *extra: str, speed: str = "5") -> FleetProcess:
        proc = FleetProcess(world, truth, *extra, speed=speed)
        started.append(proc)
        return proc

    yield start
    for proc in started:
        if proc.process.poll() is None:
            proc.process.kill()
            proc.process.wait()
        if proc.process.stderr and not proc.process.stderr.closed:
            proc.process.stderr.close()


def _connect(session: Any, names: list[str]) -> dict[str, Backend]:
    robots = {}
    for name in names:
        backend = Backend(session, name)
        backend.connect(30.0)
        robots[name] = backend
    return robots


def _until_done(backend: Backend, goal_id: str, limit_s: float) -> dict[str, Any]:
    end = backend.time + limit_s
    while backend.time < end:
        backend.advance(0.5)
        status = backend.goal_status(goal_id)
        if status and status["status"] in protocol.TERMINAL_STATES:
            return dict(status)
    raise AssertionError(f"goal {goal_id} still running after {limit_s} s")


def test_three_robots_in_one_process_each_on_its_own_prefix(fleet_process, tmp_path: Path) -> None:
    world = load_world(FLEET)
    sim = fleet_process(FLEET, tmp_path / "sim_truth.json")
    goal = (4.3, -1.5)
    with open_session(connect=[sim.endpoint]) as session:
        robots = _connect(session, world.robot_names)
        try:
            for robot in world.robots:  # each its own backend: its start, dock, capabilities
                info = robots[robot.name].info
                assert tuple(info["start"]) == robot.start and tuple(info["dock"]) == robot.dock
                assert {"navigate", "plan", "scan"} <= set(info["capabilities"])
                assert info["lockstep"] is False
                pose = robots[robot.name].pose
                assert math.dist(pose[:2], robot.start[:2]) < 0.1
            # srv/plan: the arm of the room is straight from alpha down to (-0.5, 0.5):
            # 1.4 m by hand (1.9 - 0.5 along x = -0.5, the arm's middle)
            answer = robots["alpha"].plan((-0.5, 0.5))
            assert answer["reachable"] is True and "reason" not in answer
            assert abs(answer["length"] - 1.4) <= 0.14
            assert robots["alpha"].plan_length((-0.5, 0.5)) == answer["length"]
            wall = robots["alpha"].plan(IN_A_WALL)
            assert wall["reachable"] is False and wall["length"] is None
            assert wall["reason"] == "invalid_goal" and "wall" in wall["message"]
            assert robots["alpha"].plan_length(IN_A_WALL) is None
            # charlie's way east goes round the bench and the dividers: longer than the line
            charlie = robots["charlie"].plan_length(goal)
            assert charlie is not None and charlie > 1.5 * math.dist((1.0, -2.3), goal)
            # a navigate goal sent to bravo moves bravo, and only bravo
            goal_id, reason = robots["bravo"].send_goal("navigate", {"pose": [*goal, -1.57]})
            assert reason is None
            assert _until_done(robots["bravo"], goal_id, 60)["status"] == protocol.SUCCEEDED
            for name in ("alpha", "charlie"):
                assert robots[name].advance(0.1)["goals"] == {}
        finally:
            for backend in robots.values():
                backend.close()
    truth = sim.stop()
    assert set(truth["robots"]) == {"alpha", "bravo", "charlie"}
    assert truth["robot_collisions"] == [] and truth["world"] == "vg12_fleet"
    bravo = truth["robots"]["bravo"]
    assert math.dist(bravo["final_pose"][:2], goal) < 0.3 and bravo["distance_m"] > 1.0
    for robot in world.robots:
        record = truth["robots"][robot.name]
        assert record["collisions"] == 0 and record["robot_collisions"] == 0
        assert record["sim_time_s"] == truth["sim_time_s"]  # one clock for all
        if robot.name != "bravo":
            assert record["distance_m"] < 0.02
            assert math.dist(record["final_pose"][:2], robot.start[:2]) < 0.02


def test_teleoperated_into_each_other_is_a_counted_collision(fleet_process, tmp_path: Path) -> None:
    """Two robots 0.8 m apart, face to face, both driven forward by teleop: their
    footprints meet, the steps into each other are refused, one contact is counted."""
    path = _world(
        tmp_path / "w",
        "  - {name: a, start: [1.5, 0.35, 0.0]}\n  - {name: b, start: [2.3, 0.35, 3.1416]}\n",
    )
    sim = fleet_process(path, tmp_path / "sim_truth.json", speed="2")
    with open_session(connect=[sim.endpoint]) as session:
        robots = _connect(session, ["a", "b"])
        try:
            keys = {name: protocol.Keys(name) for name in robots}
            for key in keys.values():
                session.put(key.teleop_takeover, protocol.encode({"active": True}))
            end = robots["a"].time + 8.0
            while robots["a"].time < end:  # 10 Hz of wall time: within the 0.5 s dead-man
                for key in keys.values():
                    session.put(key.cmd_vel, protocol.encode({"linear": 0.15, "angular": 0.0}))
                time.sleep(0.1)
                robots["a"].advance(0.05)
            assert robots["a"].snapshot["teleop"] and robots["b"].advance(0.05)["teleop"]
        finally:
            for backend in robots.values():
                backend.close()
    truth = sim.stop()
    events = truth["robot_collisions"]
    assert len(events) == 1, events  # both kept pushing: one contact, not one per step
    event = events[0]
    assert set(event["robots"]) == {"a", "b"} and 0.0 < event["t"] <= truth["sim_time_s"]
    pa, pb = event["positions"]["a"], event["positions"]["b"]
    assert 1.55 < pa[0] < pb[0] < 2.25  # they met between their starts
    for name in ("a", "b"):
        record = truth["robots"][name]
        assert record["robot_collisions"] == 1 and record["collisions"] == 0
        assert record["distance_m"] > 0.1
    final_a, final_b = truth["robots"]["a"]["final_pose"], truth["robots"]["b"]["final_pose"]
    assert not overlap(final_a, final_b)  # refused steps: they touch, never interpenetrate
    assert final_b[0] - final_a[0] < 0.281 + 0.03  # ... and stand against each other


def test_one_robot_of_a_fleet_world_runs_lockstep(fleet_process, tmp_path: Path) -> None:
    sim = fleet_process(FLEET, tmp_path / "sim_truth.json", "--robot", "bravo", speed="max")
    with open_session(connect=[sim.endpoint]) as session:
        robots = _connect(session, ["bravo"])
        try:
            assert robots["bravo"].lockstep is True
            assert robots["bravo"].advance(2.0)["t"] == pytest.approx(2.0)
            with pytest.raises(BackendLost):
                Backend(session, "alpha").connect(1.0)  # not simulated: only bravo
        finally:
            robots["bravo"].close()
    truth = sim.stop()
    assert list(truth["robots"]) == ["bravo"] and truth["sim_time_s"] == pytest.approx(2.0)


def test_embedded_simulator_serves_a_chosen_fleet(tmp_path: Path) -> None:
    from eva_missions.embedded_sim import spawn_embedded_sim

    truth = tmp_path / "sim_truth.json"
    sim = spawn_embedded_sim(str(FLEET), ["alpha", "charlie"], 5.0, 0, truth)
    try:
        with open_session(connect=[sim.endpoint]) as session:
            robots = _connect(session, ["alpha", "charlie"])
            for backend in robots.values():
                backend.close()
            with pytest.raises(BackendLost):
                Backend(session, "bravo").connect(1.0)
    finally:
        sim.stop()
    assert sim.process.returncode == 0  # stopped by SIGTERM: a clean exit
    assert set(json.loads(truth.read_text())["robots"]) == {"alpha", "charlie"}
    bad = spawn_embedded_sim(str(FLEET), ["alpha", "zulu"], 5.0, 0, tmp_path / "t2.json")
    try:
        bad.process.wait(60)
        assert bad.process.returncode == 2
        assert "no robot 'zulu'" in (bad.failure() or "")
    finally:
        bad.stop()


# -- in one process: sensing and avoiding each other --------------------------------------------
def _last_scan(sim: Any) -> np.ndarray:
    scans = [m for kind, m in sim.outbox if kind == "scan"]
    assert scans, "no scan in the outbox"
    return np.asarray(scans[-1]["ranges"], dtype=float)


def test_a_robots_lidar_sees_another_robot_in_front(tmp_path: Path) -> None:
    """a looks east along the north corridor; b stands 1 m ahead. Alone, a's forward
    beams reach the east wall (3.3 m away, or nothing within 3.5 m); with b there they
    end on b's near face, 1.0 - 0.281 / 2 = 0.86 m ahead."""
    path = _world(
        tmp_path / "w",
        "  - {name: a, start: [2.0, 0.35, 0.0]}\n  - {name: b, start: [3.0, 0.35, 3.1416]}\n",
    )
    world = load_world(path)
    forward = [-2, -1, 0, 1, 2]  # beams around 0 rad (1 degree apart)
    alone = Fleet(world, ["a"])
    alone.step(0.4)
    behind = _last_scan(alone.sims["a"])[forward]
    assert np.all(~np.isfinite(behind) | (behind > 3.0)), behind
    both = Fleet(world)
    both.step(0.4)
    ranges = _last_scan(both.sims["a"])[forward]
    assert np.all(np.isfinite(ranges)) and np.all(np.abs(ranges - 0.86) < 0.06), ranges
    # b's LiDAR sees a just as well, and a's costmap now holds b as an obstacle
    assert abs(float(np.median(_last_scan(both.sims["b"])[forward])) - 0.86) < 0.06
    assert _marked_near(both.sims["a"].navigator.costmap, (2.86, 0.35))
    assert not _marked_near(alone.sims["a"].navigator.costmap, (2.86, 0.35))


def _marked_near(costmap: Any, xy: tuple[float, float], radius: float = 0.1) -> bool:
    """Whether the costmap's obstacle layer (what the LiDAR saw) has a cell near ``xy``."""
    ix, iy = costmap.world_to_cell(*xy)
    r = int(math.ceil(radius / costmap.resolution))
    return bool(costmap.dynamic[iy - r : iy + r + 1, ix - r : ix + r + 1].any())


def test_two_robots_sent_head_on_pass_each_other_without_collision(tmp_path: Path) -> None:
    """Each is sent to the other's start across the open south-west part of the room;
    each sees the other coming, replans round it, and both arrive: zero contacts."""
    path = _world(
        tmp_path / "w",
        "  - {name: a, start: [0.7, -1.0, 0.0]}\n  - {name: b, start: [2.6, -1.0, 3.1416]}\n",
    )
    fleet = Fleet(load_world(path))
    a, b = fleet.sims["a"], fleet.sims["b"]
    assert a.send_goal("ga", "navigate", {"pose": [2.6, -1.0, 0.0]}) is None
    assert b.send_goal("gb", "navigate", {"pose": [0.7, -1.0, 3.1416]}) is None
    closest = math.inf
    for _ in range(120):
        fleet.step(0.5)
        closest = min(closest, math.dist(a.body.pose[:2], b.body.pose[:2]))
        if a.motion_goal is None and b.motion_goal is None:
            break
    assert a.goals["ga"].status == protocol.SUCCEEDED, a.goals["ga"].result
    assert b.goals["gb"].status == protocol.SUCCEEDED, b.goals["gb"].result
    truth = fleet.truth_record()
    assert truth["robot_collisions"] == [] and closest > 0.3  # they did pass each other
    for name in ("a", "b"):
        assert truth["robots"][name]["robot_collisions"] == 0
        assert truth["robots"][name]["collisions"] == 0
