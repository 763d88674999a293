"""End to end through ROS 1: ``eva run MISSION --connect`` -> ``eva ros1-bridge`` ->
rosmaster, move_base, tf, /scan, /cmd_vel, camera, gas -> ``eva ros1-sim``.

The mission files are the ones that run on the simulator, unchanged. Ground truth comes
only from the ROS simulator's ``sim_truth.json``.
"""

from __future__ import annotations

import json
import math
import signal
import time
from pathlib import Path

from ros1_fixtures import ros1_backend, ros1_shared  # noqa: F401 - fixtures
from ros1_harness import Ros1Backend, eva_command, eva_popen

GOTO = "missions/goto.yaml"


def _run(backend: Ros1Backend, mission: str, report: Path, *params: str, timeout: float = 150):
    args = ["run", mission, "--connect", backend.endpoint, "--report", str(report)]
    for p in params:
        args += ["--param", p]
    return eva_command(*args, timeout=timeout)


def _report(report: Path) -> dict:
    return json.loads((report / "report.json").read_text())


def _fresh_truth(backend: Ros1Backend, after: float) -> dict:
    """The truth file as rewritten after the wall time ``after`` (it is every second)."""
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        if backend.truth_path.stat().st_mtime > after:
            return backend.truth()
        time.sleep(0.1)
    raise AssertionError("sim_truth.json was not rewritten")


def test_goto_reaches_the_goal_through_move_base(ros1_shared: Ros1Backend, tmp_path: Path):
    collisions_before = ros1_shared.truth()["collisions"]
    result = _run(ros1_shared, GOTO, tmp_path, "goal=[4.8,-1.0,0]")
    assert result.returncode == 0, result.stderr
    report = _report(tmp_path)
    assert report["status"] == "SUCCESS"
    truth = _fresh_truth(ros1_shared, time.time())
    x, y, _ = truth["final_pose"]
    assert math.hypot(x - 4.8, y + 1.0) <= 0.25
    assert truth["collisions"] == collisions_before
    assert "trajectory" not in report and "collisions" not in report


def test_goal_in_a_wall_is_invalid_before_move_base(ros1_shared: Ros1Backend, tmp_path: Path):
    # move_base would have ended it ABORTED (reason unreachable): invalid_goal is the
    # bridge's own check of /map, before anything was sent; the message says which cell
    for goal, why in (("[-1.525,0.875,0]", "in an occupied cell of /map"),
                      ("[40,40]", "off /map")):  # fmt: skip
        report = tmp_path / why.split()[0]
        result = _run(ros1_shared, GOTO, report, f"goal={goal}")
        assert result.returncode == 1, result.stderr
        assert _report(report)["reason"] == "invalid_goal"
        failures = [e["detail"] for e in _report(report)["events"] if e["type"] == "skill_failure"]
        assert why in failures[0]["message"]


def test_obstacle_inspection_with_photos(ros1_shared: Ros1Backend, tmp_path: Path):
    collisions_before = ros1_shared.truth()["collisions"]
    result = _run(ros1_shared, "missions/obstacle_inspection.yaml", tmp_path, timeout=170)
    assert result.returncode == 0, result.stderr
    report = _report(tmp_path)
    assert report["status"] == "SUCCESS"
    truth = _fresh_truth(ros1_shared, time.time())
    assert truth["collisions"] == collisions_before
    found = report["obstacles"]
    # both objects of the world, and nothing else, found from the bridge's /scan
    for obstacle in truth["obstacles"]:
        cx, cy = obstacle["center"]
        assert any(math.hypot(o["x"] - cx, o["y"] - cy) < 0.3 for o in found)
    assert len(found) == len(truth["obstacles"])
    photos = [o["photo"] for o in found]
    assert all(photos)
    for photo in photos:
        data = (tmp_path / photo).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000
    circled = [e for e in report["events"] if e["type"] == "circled"]
    assert circled and circled[0]["detail"]["arc_deg"] >= 300


def test_circle_obstacle_drives_around_it_on_cmd_vel(ros1_shared: Ros1Backend, tmp_path: Path):
    target = (4.5, 0.1)  # the cylinder of vg12_obstacles
    mission = tmp_path / "circle.yaml"
    mission.write_text(
        "mission: circle_it\nroot:\n  sequence:\n"
        f"    - circle_obstacle: {{target: [{target[0]}, {target[1]}], output: shape}}\n"
    )
    collisions_before = ros1_shared.truth()["collisions"]
    started = time.time()
    result = _run(ros1_shared, str(mission), tmp_path / "r")
    assert result.returncode == 0, result.stderr
    report = _report(tmp_path / "r")
    circled = [e for e in report["events"] if e["type"] == "circled"][0]["detail"]
    assert circled["arc_deg"] >= 300
    truth = _fresh_truth(ros1_shared, time.time())
    assert truth["collisions"] == collisions_before
    # the true path went all the way round the cylinder, clear of it
    t_end = truth["sim_time_s"]
    span = max(0.0, (time.time() - started) * ros1_shared.speed + 5.0)
    recent = [p for p in truth["trajectory"] if p[0] >= t_end - span]
    bearings = [
        math.atan2(p[2] - target[1], p[1] - target[0])
        for p in recent
        if 0.35 <= math.hypot(p[1] - target[0], p[2] - target[1]) <= 1.0
    ]
    assert bearings
    turned = sum(
        abs(math.remainder(b - a, math.tau)) for a, b in zip(bearings, bearings[1:], strict=False)
    )
    assert turned >= math.radians(300)


def test_gas_check_reads_eva_gas_level(ros1_shared: Ros1Backend, tmp_path: Path):
    mission = tmp_path / "gas.yaml"
    mission.write_text(
        "mission: gas_here_and_there\nroot:\n  sequence:\n"
        "    - gas_check: {at: [-0.8, 1.2], samples: 6, threshold: 17.7, output: near}\n"
        "    - gas_check: {at: [3.5, 0.25], samples: 6, threshold: 17.7, output: far}\n"
    )
    result = _run(ros1_shared, str(mission), tmp_path / "r")
    assert result.returncode == 0, result.stderr
    checks = [e["detail"] for e in _report(tmp_path / "r")["events"] if e["type"] == "gas_check"]
    near, far = checks
    assert near["n"] == far["n"] == 6
    assert near["above"] and near["mean"] > 20.0  # the leak at (-1.5, 1.0)
    assert not far["above"] and far["mean"] < near["mean"] / 4


def test_cancel_stops_the_robot(ros1_shared: Ros1Backend, tmp_path: Path):
    report = tmp_path / "r"
    run = eva_popen(
        "run",
        GOTO,
        "--connect",
        ros1_shared.endpoint,
        "--report",
        str(report),
        "--param",
        "goal=[-0.5,2.4,0]",
        stderr_path=tmp_path / "stderr",
    )
    try:
        journal = report / "events.jsonl"
        deadline = time.monotonic() + 30
        while "skill_start" not in (journal.read_text() if journal.exists() else ""):
            assert time.monotonic() < deadline and run.poll() is None
            time.sleep(0.05)
        time.sleep(1.5)  # driving (7.5 s of simulated time)
        run.send_signal(signal.SIGINT)
        assert run.wait(30) == 130, (tmp_path / "stderr").read_text()
        cancelled_at = time.time()
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert _report(report)["status"] == "CANCELLED"
    time.sleep(1.5)
    truth = _fresh_truth(ros1_shared, cancelled_at + 1.2)
    last = [p for p in truth["trajectory"] if p[0] >= truth["sim_time_s"] - 5.0]
    moved = max(math.hypot(p[1] - last[0][1], p[2] - last[0][2]) for p in last)
    assert moved < 0.01  # standing still for the last 5 s of simulated time
    assert math.hypot(last[-1][1] + 0.5, last[-1][2] - 2.4) > 0.5  # short of the goal


def test_killed_ros_master_gives_backend_lost(ros1_backend: Ros1Backend, tmp_path: Path):
    report = tmp_path / "r"
    run = eva_popen(
        "run",
        GOTO,
        "--connect",
        ros1_backend.endpoint,
        "--report",
        str(report),
        "--param",
        "goal=[4.8,-1.0,0]",
        stderr_path=tmp_path / "stderr",
        ride_out_stalls=False,  # losing the backend is what this test is about
    )
    try:
        journal = report / "events.jsonl"
        deadline = time.monotonic() + 30
        while "skill_start" not in (journal.read_text() if journal.exists() else ""):
            assert time.monotonic() < deadline and run.poll() is None
            time.sleep(0.05)
        time.sleep(0.5)
        killed = ros1_backend.kill_master()
        # the executive journals backend_lost as soon as it sees the bridge's token go
        while "backend_lost" not in journal.read_text():
            assert time.monotonic() - killed < 10, "no backend_lost"
            time.sleep(0.02)
        executive_saw = time.monotonic() - killed
        assert ros1_backend.bridge is not None and ros1_backend.sim is not None
        assert ros1_backend.bridge.wait(10) == 1
        assert ros1_backend.sim.wait(10) == 1  # the simulator also stops without a master
        assert run.wait(20) == 1
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert executive_saw <= 2.0, executive_saw
    assert "ROS master" in ros1_backend.log("ros1-bridge").splitlines()[-1]
    final = _report(report)
    assert final["status"] == "FAILURE" and final["reason"] == "backend_lost"


def test_return_to_dock_then_charge_on_it(ros1_shared: Ros1Backend, tmp_path: Path):
    from eva_missions.backend import Backend
    from eva_missions.transport.session import open_session

    dock = (-0.5, 2.4)  # vg12_obstacles' dock, known to the bridge from /eva/dock
    mission = tmp_path / "dock.yaml"
    mission.write_text("mission: home\nroot:\n  return_to_dock: {until: 0.05}\n")
    result = _run(ros1_shared, str(mission), tmp_path / "r")
    assert result.returncode == 0, result.stderr
    x, y, _ = _fresh_truth(ros1_shared, time.time())["final_pose"]
    assert math.hypot(x - dock[0], y - dock[1]) <= 0.2
    with open_session(connect=[ros1_shared.endpoint]) as session:
        backend = Backend(session, ros1_shared.robot)
        try:
            backend.connect(30.0)
            assert "dock" in backend.info["capabilities"]
            assert backend.info["dock"][:2] == list(dock)
            start = backend.snapshot["battery"]
            goal_id, reason = backend.send_goal("dock", {"until": start + 0.0005})
            assert reason is None
            charging, end = False, backend.time + 60
            while True:
                snapshot = backend.advance(0.2)
                charging = charging or snapshot["charging"]
                status = (backend.goal_status(goal_id) or {}).get("status")
                if status not in ("accepted", "executing"):
                    break
                assert backend.time < end, "did not charge"
            assert status == "succeeded"
            assert charging and backend.snapshot["battery"] >= start + 0.0005 - 1e-4
        finally:
            backend.close()
