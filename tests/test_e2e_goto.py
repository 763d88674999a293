"""End-to-end slice: a YAML mission drives the real simulator process over zenoh."""

from __future__ import annotations

import math
import signal
import time
from pathlib import Path

from conftest import VG12, eva, read_json, write_two_room_map, write_world


def test_goto_mission_reaches_the_goal_without_collision(tmp_path: Path) -> None:
    result = eva("run", "missions/goto.yaml", "--report", str(tmp_path), "--seed", "3")
    assert result.returncode == 0, result.stderr
    report = read_json(tmp_path / "report.json")
    truth = read_json(tmp_path / "sim_truth.json")
    assert report["status"] == "SUCCESS"
    x, y, _ = truth["final_pose"]
    assert math.hypot(x - 4.8, y + 1.0) <= 0.25
    assert truth["collisions"] == 0
    assert truth["distance_m"] > 4.8
    # the report holds the estimate, at least 1 Hz of path, and the skill's events
    assert math.hypot(report["final_pose"][0] - 4.8, report["final_pose"][1] + 1.0) <= 0.2
    times = [p[0] for p in report["path"]]
    assert max(b - a for a, b in zip(times, times[1:], strict=False)) <= 1.0 + 1e-6
    kinds = [e["type"] for e in report["events"]]
    assert kinds[0] == "mission_start" and kinds[-1] == "mission_end"
    ends = [e for e in report["events"] if e["type"] == "skill_end"]
    assert ends and ends[-1]["detail"]["outcome"] == "SUCCESS"
    assert "collisions" not in report and "trajectory" not in report  # truth stays out
    journal = (tmp_path / "events.jsonl").read_text().splitlines()
    assert len(journal) == len(report["events"])


def test_param_override_and_goal_in_a_wall_fails_with_invalid_goal(tmp_path: Path) -> None:
    result = eva(
        "run", "missions/goto.yaml", "--report", str(tmp_path), "--param", "goal=[-1.525, 0.875, 0]"
    )
    assert result.returncode == 1
    report = read_json(tmp_path / "report.json")
    assert report["status"] == "FAILURE"
    assert report["reason"] == "invalid_goal"
    failures = [e for e in report["events"] if e["type"] == "skill_failure"]
    assert failures[0]["detail"]["reason"] == "invalid_goal"


def test_goal_off_the_map_is_invalid(tmp_path: Path) -> None:
    result = eva("run", "missions/goto.yaml", "--report", str(tmp_path), "--param", "goal=[40, 40]")
    assert result.returncode == 1
    assert read_json(tmp_path / "report.json")["reason"] == "invalid_goal"


def test_unreachable_goal_fails_with_unreachable(tmp_path: Path) -> None:
    world_dir = tmp_path / "world"
    write_two_room_map(world_dir)
    world = write_world(
        world_dir, "map: map.yaml\nrobot: {start: [1.0, 1.5, 0.0]}\n", map_from=None
    )
    result = eva(
        "run",
        "missions/goto.yaml",
        "--world",
        str(world),
        "--report",
        str(tmp_path / "r"),
        "--param",
        "goal=[3.5, 1.5, 0]",
    )
    assert result.returncode == 1, result.stderr
    assert read_json(tmp_path / "r" / "report.json")["reason"] == "unreachable"


def test_sigint_cancels_the_action_and_writes_a_cancelled_report(tmp_path: Path, eva_run) -> None:
    # Real time: the stop is asserted within 0.5 s of backend time, and at --speed 4 that
    # was 0.125 s of wall time for the cancel to arrive (a loaded CI run's link stall
    # took 0.45 s: the robot stopped 1.8 sim s after the halt).
    run = eva_run("missions/goto.yaml", report=tmp_path, speed="1")
    assert run.wait_for("skill_start", 120)  # start-up on a loaded machine
    time.sleep(1.0)
    run.process.send_signal(signal.SIGINT)
    returncode, stderr = run.finish(30)
    assert returncode == 130, stderr
    report = read_json(tmp_path / "report.json")
    assert report["status"] == "CANCELLED"
    truth = read_json(tmp_path / "sim_truth.json")
    halted = [e["t"] for e in report["events"] if e["type"] == "skill_halted"]
    assert halted, "the running skill was not halted"
    stopped = [e for e in report["events"] if e["type"] == "robot_stopped"]
    assert stopped and stopped[0]["t"] - halted[0] <= 0.5
    # the true robot did not move after the stop was seen
    trajectory = truth["trajectory"]
    at_stop = min(trajectory, key=lambda p: abs(p[0] - stopped[0]["t"]))
    assert math.hypot(trajectory[-1][1] - at_stop[1], trajectory[-1][2] - at_stop[2]) < 0.005
    assert 0.05 < truth["distance_m"] < 4.0


def test_killed_backend_fails_the_mission_with_backend_lost_within_2_s(
    tmp_path: Path, sim_process, eva_run
) -> None:
    sim = sim_process(VG12, speed="2")
    run = eva_run(
        "missions/goto.yaml", "--connect", sim.endpoint, report=tmp_path, ride_out_stalls=False
    )
    assert run.wait_for("skill_start", 120)  # start-up on a loaded machine
    sim.process.kill()
    killed_at = time.monotonic()
    returncode, _ = run.finish(20)
    assert time.monotonic() - killed_at <= 2.5
    assert returncode == 1
    report = read_json(tmp_path / "report.json")
    assert report["reason"] == "backend_lost"
    failures = [e for e in report["events"] if e["type"] == "skill_failure"]
    assert failures and failures[-1]["detail"]["reason"] == "backend_lost"


def test_a_second_run_on_a_robot_another_run_drives_is_refused(sim_process, tmp_path) -> None:
    # It preempted the first run's goal without a word: the first failed "preempted" and
    # the second said SUCCESS.
    import subprocess
    import sys

    from conftest import ROOT, wait_until

    sim = sim_process(speed="2")
    sim.wait_listening()
    first = subprocess.Popen(
        [sys.executable, "-m", "eva_missions.cli", "run", "missions/route.yaml"]
        + ["--connect", sim.endpoint, "--report", str(tmp_path / "a"), "--control", "none"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        journal = tmp_path / "a" / "events.jsonl"
        assert wait_until(lambda: journal.exists() and "skill_start" in journal.read_text(), 60)
        time.sleep(1.0)  # its first goal is under way
        second = eva(
            "run", "missions/goto.yaml", "--connect", sim.endpoint,
            "--report", str(tmp_path / "b"), "--control", "none", timeout=60,
        )  # fmt: skip
        assert second.returncode == 2, second.stderr
        line = second.stderr.strip().splitlines()[-1]
        assert line.startswith("eva run: robot 'eva' is busy: another executive's goal "), line
        assert first.poll() is None  # the first run goes on, undisturbed
        assert "preempted" not in journal.read_text()
    finally:
        first.send_signal(signal.SIGINT)
        try:
            first.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            first.kill()
            first.communicate()
