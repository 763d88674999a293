"""Pause, resume and cancel over zenoh from another process: the route resumes in place."""

from __future__ import annotations

import math
import time
from pathlib import Path

from conftest import eva, read_json

from eva_missions.transport.session import free_loopback_endpoint

ROUTE = "route=[[1.0, -2.3], [2.75, -0.8], [3.5, 0.25]]"
# operator commands on a loaded machine: the executive answers between ticks
REMOTE_WAIT = ("--timeout", "15")


def test_pause_and_resume_continue_the_route_at_its_checkpoint(tmp_path: Path, eva_run) -> None:
    run = eva_run("missions/route.yaml", "--param", ROUTE, report=tmp_path, speed="2")
    assert run.wait_for("checkpoint_reached")
    assert eva("pause", "--connect", run.control, *REMOTE_WAIT).returncode == 0
    again = eva("pause", "--connect", run.control, *REMOTE_WAIT)  # changes nothing: exit 1
    assert again.returncode == 1 and "ok=False" in again.stdout, again
    assert "why=already paused" in again.stdout, again
    refused = eva("goto", "1", "1", "--connect", run.control, *REMOTE_WAIT)  # a route's: no
    assert refused.returncode == 1, refused
    assert refused.stderr.strip() == (
        "eva goto: this mission takes no goto goals (no goto_queue skill): none would run"
    ), refused.stderr  # in the mission's words, without the key it came on
    time.sleep(1.0)  # 2 s of sim time paused
    status = eva("status", "--connect", run.control, *REMOTE_WAIT)
    assert '"state": "paused"' in status.stdout
    assert eva("resume", "--connect", run.control, *REMOTE_WAIT).returncode == 0
    returncode, stderr = run.finish()
    assert returncode == 0, stderr
    report = read_json(tmp_path / "report.json")
    events = report["events"]
    kinds = [e["type"] for e in events]
    paused_at = events[kinds.index("mission_paused")]["t"]
    resumed_at = events[kinds.index("mission_resumed")]["t"]
    assert resumed_at - paused_at >= 1.0
    # The robot stood still while paused: the true pose from the simulator, not an event.
    # pause() returns once the robot reports zero velocity (its braking is the first
    # samples); from then until the resume it must not creep.
    stopped = next(
        e for e in events[kinds.index("mission_paused") :] if e["type"] == "robot_stopped"
    )
    assert stopped["t"] <= paused_at + 0.5 and stopped["t"] < resumed_at
    trajectory = read_json(tmp_path / "sim_truth.json")["trajectory"]
    still = [p for p in trajectory if stopped["t"] <= p[0] <= resumed_at]
    assert len(still) >= 10  # truth sampled through the pause
    xs, ys, yaws = ([p[k] for p in still] for k in (1, 2, 3))
    assert max(xs) - min(xs) <= 0.005 and max(ys) - min(ys) <= 0.005
    assert max(yaws) - min(yaws) <= 0.005
    braking = [p for p in trajectory if paused_at <= p[0] <= stopped["t"]]
    assert math.dist(braking[0][1:3], braking[-1][1:3]) <= 0.05  # stopped within 5 cm
    # and it moved on after the resume
    after = [p for p in trajectory if p[0] >= resumed_at]
    assert math.dist(after[0][1:3], after[-1][1:3]) > 0.5
    resumed = [e for e in events if e["type"] == "route_resumed"]
    assert resumed and resumed[0]["detail"]["checkpoint"] >= 1
    reached = [e["detail"]["index"] for e in events if e["type"] == "checkpoint_reached"]
    assert reached == [0, 1, 2]  # every checkpoint once: the route did not start over
    assert report["checkpoints"]["skipped"] == []


def test_remote_command_without_a_mission_is_a_clear_error() -> None:
    endpoint = free_loopback_endpoint()
    result = eva("pause", "--connect", endpoint, "--timeout", "1")
    assert result.returncode == 1
    assert f"no mission of robot 'eva' answers at {endpoint}" in result.stderr, result.stderr
    lockdown = eva("lockdown", "--connect", endpoint, "--timeout", "1")
    assert lockdown.returncode == 1
    assert "served by eva watch --schedule" in lockdown.stderr, lockdown.stderr
