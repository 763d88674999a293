"""``eva watch --robots``: the fleet answers alarms end to end, with real simulators and
a real executive over zenoh.

Here each robot is its own backend process (as real robots are), all three on the vg12
map; only robot a's simulator simulates the platform's detector (the platform has one).
"""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import ROOT, SimProcess, read_json, wait_until, write_world

from eva_missions import protocol
from eva_missions.transport.session import free_loopback_endpoint, open_session

LEAK = "gas_leaks: [{center: [1.3, 0.2], spread: 2.0, noise: 0.5}]\n"
DETECTOR = "gas_detectors: [{id: gd-1, position: [0.15, 0.84]}]\n"
SPEED = "2"
FLEET_WORLD = str(ROOT / "worlds" / "vg12_fleet" / "world.yaml")

pytestmark = pytest.mark.xdist_group("fleet")


def _fleet(tmp_path: Path, starts: dict[str, str]) -> dict[str, SimProcess]:
    sims = {}
    for robot, start in starts.items():
        body = f"map: map.yaml\nrobot: {{start: [{start}, 0.0]}}\n{LEAK}"
        if robot == "a":
            body += DETECTOR
        world = write_world(tmp_path / f"world-{robot}", body)
        sims[robot] = SimProcess(world, SPEED, ("--robot", robot))
    for sim in sims.values():
        sim.wait_listening()
    return sims


def _watch(
    report: Path, sims: dict[str, SimProcess], *extra: str, control: str | None = None
) -> subprocess.Popen[str]:
    connect = ",".join(sim.endpoint for sim in sims.values())
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "watch",
            "missions/gas_alarm_response.yaml",
            "--robots",
            ",".join(sims),
            "--connect",
            connect,
            "--report",
            str(report),
            "--control",
            control or free_loopback_endpoint(),
            # a robot whose link stalls under load for a moment is not lost; a killed one
            # still is, within the 5 s the fleet has to hand its alarm on (a loaded CI run
            # lost c to a 1.4 s stall after b was killed, and the alarm went on to a)
            "--reconnect-s",
            "2",
            *extra,
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _story(watch: subprocess.Popen[str], report: Path) -> str:
    """Why b never answered: what the watch printed and recorded, and the run folders."""
    if watch.poll() is None:
        watch.kill()
    _, stderr = watch.communicate()
    folders = sorted(p.name for p in report.iterdir()) if report.exists() else []
    record = report / "watch.json"
    events = read_json(record).get("events", [])[-15:] if record.exists() else "no watch.json"
    return f"b never answered; folders {folders}; events {events}; stderr {stderr[-1500:]}"


def _finish(watch: subprocess.Popen[str], timeout: float = 180) -> tuple[int, str]:
    try:
        _, stderr = watch.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        watch.kill()
        _, stderr = watch.communicate()
        raise AssertionError(f"eva watch did not end: {stderr[-2000:]}") from None
    return watch.returncode, stderr


def test_the_nearest_robot_answers_and_a_lost_one_is_replaced(tmp_path: Path) -> None:
    # b stands beside the detector, c 3.4 m away, a 5 m away: b answers; b's backend is
    # killed on the way; the alarm goes to c, which confirms it.
    sims = _fleet(tmp_path, {"a": "4.0, -2.35", "b": "0.6, 0.3", "c": "3.5, 0.25"})
    report = tmp_path / "report"
    watch = _watch(report, sims, "--duration", "150")
    try:
        b_run = report / "alarm-01-gd-1-b"
        answered = wait_until(lambda: (b_run / "events.jsonl").exists(), 120)
        assert answered, _story(watch, report)
        time.sleep(1.0)  # b is on its way
        os.kill(sims["b"].process.pid, signal.SIGKILL)
        killed_at = time.monotonic()
        assert wait_until(lambda: any(report.glob("alarm-*-gd-1-c")), 30)
        reassigned_after = time.monotonic() - killed_at
        code, stderr = _finish(watch)
    finally:
        if watch.poll() is None:
            watch.kill()
        for sim in sims.values():
            sim.stop()
    assert code == 0, stderr
    assert reassigned_after <= 5.0
    record = read_json(report / "watch.json")
    (alarm,) = record["alarms"]
    assert alarm["chosen"]["robot"] == "b"
    ranked = {c["robot"]: c for c in alarm["chosen"]["candidates"]}
    assert ranked["b"]["eta_s"] < ranked["c"]["eta_s"] < ranked["a"]["eta_s"]
    (move,) = alarm["reassignments"]
    assert move["from"] == "b" and move["to"] == "c" and "lost" in move["reason"]
    assert alarm["robot"] == "c" and alarm["outcome"] == "confirmed"
    assert record["robots"]["b"]["state"] == "lost"
    runs = {(r["robot"], r["mission"]): r for r in record["runs"]}
    assert runs[("b", "gas_alarm_response")]["reason"] == "backend_lost"
    assert runs[("c", "gas_alarm_response")]["status"] == "SUCCESS"


def test_a_robot_taken_over_hands_its_alarm_on_and_its_response_was_on_show(
    tmp_path: Path,
) -> None:
    # b is the nearest and answers; its status and tree go out on its control
    # keys (what eva monitor --robot b shows). An operator then takes b over: the alarm
    # goes to a, which confirms it, and b is not sent again while taken over.
    # b 1.9 m from the detector, a 3.4 m: b answers, and its response lasts long enough
    # (a drive, then the samples) for the takeover to come while it runs
    sims = _fleet(tmp_path, {"a": "3.5, 0.25", "b": "2.0, 0.35"})
    report, control = tmp_path / "report", free_loopback_endpoint()
    watch = _watch(report, sims, "--duration", "120", control=control)
    statuses: queue.SimpleQueue[dict] = queue.SimpleQueue()
    release = threading.Event()
    try:
        with (
            open_session(connect=[control]) as monitor,
            open_session(connect=[sims["b"].endpoint]) as teleop,
        ):
            keys = protocol.Keys("b")
            subscriber = monitor.declare_subscriber(
                keys.mission("status"),
                lambda s: statuses.put(protocol.decode(s.payload.to_bytes())),
            )
            answered = wait_until(lambda: any(report.glob("alarm-*-gd-1-b")), 120)
            assert answered, _story(watch, report)
            assert wait_until(lambda: _shows(statuses, "gas_alarm_response"), 20)

            def hold() -> None:  # eva teleop: the takeover, and cmd_vel at 10 Hz
                teleop.put(keys.teleop_takeover, protocol.encode({"active": True}))
                while not release.wait(0.1):
                    teleop.put(keys.cmd_vel, protocol.encode({"linear": 0.0, "angular": 0.0}))
                teleop.put(keys.teleop_takeover, protocol.encode({"active": False}))

            holder = threading.Thread(target=hold, daemon=True)
            holder.start()
            handed_on = wait_until(lambda: any(report.glob("alarm-*-gd-1-a")), 60)
            release.set()
            holder.join(5)
            subscriber.undeclare()
        assert handed_on, _story(watch, report)
        code, stderr = _finish(watch)
    finally:
        release.set()
        if watch.poll() is None:
            watch.kill()
        for sim in sims.values():
            sim.stop()
    assert code == 0, stderr
    record = read_json(report / "watch.json")
    (alarm,) = record["alarms"]
    assert alarm["chosen"]["robot"] == "b"
    (move,) = alarm["reassignments"]
    assert move["from"] == "b" and move["to"] == "a" and "taken over" in move["reason"]
    assert alarm["robot"] == "a" and alarm["outcome"] == "confirmed"
    runs = {(r["robot"], r["mission"]): r for r in record["runs"]}
    assert runs[("b", "gas_alarm_response")]["reason"] == "taken_over"
    assert runs[("a", "gas_alarm_response")]["status"] == "SUCCESS"


def _shows(statuses: queue.SimpleQueue[dict], mission: str) -> bool:
    while not statuses.empty():
        if statuses.get().get("mission") == mission:
            return True
    return False


def test_bad_fleet_arguments_are_one_line(tmp_path: Path) -> None:
    for extra, message in (
        (("--robots", "a,a"), "named twice"),
        (("--robots", "a,b", "--param", "z:standoff=1"), "'z' is not one of --robots a,b"),
        (("--robots", "a", "--connect", "tcp/127.0.0.1:1,nonsense"), "--connect"),
        # named as given: the robot's prefix kept, the fleet simulator's refusal as its own
        (
            ("--robots", "alpha,bravo", "--param", "alpha:lapz=1", "--world", FLEET_WORLD),
            "eva watch: --param alpha:lapz: none of the missions has a parameter 'lapz'",
        ),
        (
            ("--robots", "alpha,zulu", "--world", FLEET_WORLD),
            "eva watch: --robots: no robot 'zulu' in ",
        ),
    ):
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "eva_missions.cli",
                "watch",
                "missions/gas_alarm_response.yaml",
                *extra,
                "--report",
                str(tmp_path / "r"),
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert result.returncode == 2, result.stderr
        (line,) = result.stderr.strip().splitlines()
        assert message in line and "Traceback" not in result.stderr


def test_three_robots_in_one_world_the_nearest_answers_and_none_collide(tmp_path: Path) -> None:
    # The fleet world's three robots patrol their own corners of vg12; a leak by the
    # south-west detector: charlie, patrolling nearby, answers; the others go on.
    fleet = (ROOT / "worlds" / "vg12_fleet" / "world.yaml").read_text()
    body = fleet.replace("map: ../vg12/map.yaml", "map: map.yaml").split("gas_leaks:")[0]
    world = write_world(
        tmp_path / "world",
        body
        + "gas_leaks: [{center: [1.9, -1.5], spread: 1.5, noise: 0.5}]\n"
        + "gas_detectors: [{id: gd-sw, position: [1.6, -1.7]}]\n",
    )
    report = tmp_path / "report"
    routes = {
        "alpha": "[[-0.5, 1.2], [0.2, 0.4]]",
        "bravo": "[[4.2, -0.4], [4.6, -1.0]]",
        "charlie": "[[1.0, -1.9], [1.2, -2.2]]",
    }
    params = [
        arg for robot, route in routes.items() for arg in ("--param", f"{robot}:route={route}")
    ]
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "watch",
            "missions/patrol.yaml",
            "missions/gas_alarm_response.yaml",
            "--robots",
            "alpha,bravo,charlie",
            "--world",
            str(world),
            "--speed",
            "3",
            "--param",
            "laps=1",
            *params,
            "--duration",
            "110",
            "--report",
            str(report),
            "--control",
            free_loopback_endpoint(),
            # a loaded machine's missed state call is not a lost robot (that is the test above)
            "--reconnect-s",
            "10",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert result.returncode == 0, result.stderr
    record = read_json(report / "watch.json")
    (alarm,) = record["alarms"]
    assert alarm["robot"] == "charlie" and alarm["reassignments"] == []
    assert alarm["outcome"] == "confirmed"
    etas = {c["robot"]: c["eta_s"] for c in alarm["chosen"]["candidates"]}
    assert etas["charlie"] < min(etas["alpha"], etas["bravo"])
    assert all(c["planned"] for c in alarm["chosen"]["candidates"])  # the backends' planner
    runs = [(r["robot"], r["mission"], r["status"]) for r in record["runs"]]
    for robot in ("alpha", "bravo", "charlie"):
        assert (robot, "patrol", "SUCCESS") in runs
    truth = read_json(report / "sim_truth.json")
    assert truth["robot_collisions"] == []
    assert set(truth["robots"]) == {"alpha", "bravo", "charlie"}
