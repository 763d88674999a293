"""A kidnapped robot during a mission: the divergence is an event in the report."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

from conftest import ROOT, read_json, wait_until

from eva_missions.backend import Backend
from eva_missions.monitor import open_client_session
from eva_missions.transport.session import free_loopback_endpoint


def test_kidnap_during_a_mission_is_reported_as_divergence(tmp_path: Path) -> None:
    control = free_loopback_endpoint()
    journal = tmp_path / "events.jsonl"
    process = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "run",
            "missions/route.yaml",
            "--report",
            str(tmp_path),
            "--speed",
            "2",
            "--control",
            control,
            "--max-time",
            "40",
            "--param",
            "route=[[2.75, -0.8], [3.5, 0.25]]",
        ],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert wait_until(lambda: journal.exists() and "skill_start" in journal.read_text(), 60)
        deadline = time.monotonic() + 10
        session = open_client_session(control, lambda: time.monotonic() > deadline)
        assert session is not None
        with session:
            backend = Backend(session)  # through the executive, which routes to the backend
            backend.liveliness.wait_alive(10)
            backend.call("kidnap", {"pose": [4.5, -2.0, 2.0]})
            backend.close()
        process.communicate(timeout=120)
    finally:
        process.kill()
    events = read_json(tmp_path / "report.json")["events"]
    diverged = [e for e in events if e["type"] == "localisation_diverged"]
    assert diverged, [e["type"] for e in events][-20:]
