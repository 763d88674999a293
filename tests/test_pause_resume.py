"""Pause, resume and cancel over zenoh from another process: the route resumes in place."""

from __future__ import annotations

import time
from pathlib import Path

from conftest import eva, read_json

from eva_missions.transport.session import free_loopback_endpoint

ROUTE = "route=[[1.0, -2.3], [2.75, -0.8], [3.5, 0.25]]"


def test_pause_and_resume_continue_the_route_at_its_checkpoint(tmp_path: Path, eva_run) -> None:
    run = eva_run("missions/route.yaml", "--param", ROUTE, report=tmp_path, speed="10")
    assert run.wait_for("checkpoint_reached")
    assert eva("pause", "--connect", run.control).returncode == 0
    time.sleep(1.0)
    status = eva("status", "--connect", run.control)
    assert '"state": "paused"' in status.stdout
    assert eva("resume", "--connect", run.control).returncode == 0
    returncode, stderr = run.finish()
    assert returncode == 0, stderr
    report = read_json(tmp_path / "report.json")
    events = report["events"]
    kinds = [e["type"] for e in events]
    assert "mission_paused" in kinds and "mission_resumed" in kinds
    paused = kinds.index("mission_paused")
    assert "robot_stopped" in kinds[paused:]
    resumed = [e for e in events if e["type"] == "route_resumed"]
    assert resumed and resumed[0]["detail"]["checkpoint"] >= 1
    reached = [e["detail"]["index"] for e in events if e["type"] == "checkpoint_reached"]
    assert reached == [0, 1, 2]  # every checkpoint once: the route did not start over
    assert report["checkpoints"]["skipped"] == []


def test_remote_command_without_a_mission_is_a_clear_error() -> None:
    result = eva("pause", "--connect", free_loopback_endpoint(), "--timeout", "1")
    assert result.returncode == 1
    assert "no backend serves" in result.stderr or "no answer" in result.stderr
