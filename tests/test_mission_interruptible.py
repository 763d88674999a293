"""Mode 5: take over mid-route with `eva teleop` through the executive, drive, release;
the route continues from the checkpoint it was chasing."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from conftest import ROOT, read_json, wait_until

from eva_missions.transport.session import free_loopback_endpoint

ROUTE = "route=[[1.0, -2.3], [2.75, -0.8], [3.5, 0.25]]"


def _journal(path: Path) -> str:
    return path.read_text() if path.exists() else ""


def test_takeover_drive_release_resumes_the_route(tmp_path: Path) -> None:
    control = free_loopback_endpoint()
    journal = tmp_path / "events.jsonl"
    mission = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "run",
            "missions/interruptible_inspection.yaml",
            "--report",
            str(tmp_path),
            "--speed",
            "2",
            "--control",
            control,
            "--param",
            ROUTE,
        ],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
    )
    teleop = None
    try:
        assert wait_until(lambda: "checkpoint_reached" in _journal(journal), 90)
        teleop = subprocess.Popen(
            [sys.executable, "-m", "eva_missions.cli", "teleop", "--connect", control],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        teleop.stdin.write(b"t\nd\n")  # take over, turn on the spot
        teleop.stdin.flush()
        assert wait_until(lambda: "teleop_takeover" in _journal(journal), 20)
        time.sleep(1.5)
        teleop.stdin.write(b" \nt\nq\n")  # stop, release, quit
        teleop.stdin.flush()
        teleop.communicate(timeout=10)
        assert teleop.returncode == 0
        _, stderr = mission.communicate(timeout=180)
    finally:
        for process in (mission, teleop):
            if process is not None and process.poll() is None:
                process.kill()
    assert mission.returncode == 0, stderr
    report = read_json(tmp_path / "report.json")
    kinds = [e["type"] for e in report["events"]]
    assert kinds.index("teleop_takeover") < kinds.index("teleop_release")
    resumed = [e for e in report["events"] if e["type"] == "route_resumed"]
    assert resumed and resumed[0]["detail"]["checkpoint"] >= 1
    reached = [e["detail"]["index"] for e in report["events"] if e["type"] == "checkpoint_reached"]
    assert reached == [0, 1, 2]
    truth = read_json(tmp_path / "sim_truth.json")
    assert truth["collisions"] == 0
    # the robot turned under teleop while the mission was held: its heading changed there
    held = [e["t"] for e in report["events"] if e["type"] in ("teleop_takeover", "teleop_release")]
    during = [p for p in truth["trajectory"] if held[0] <= p[0] <= held[1]]
    assert max(p[3] for p in during) - min(p[3] for p in during) > 0.3
