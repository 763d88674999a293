"""A kidnapped robot during a mission: the divergence is an event in the report."""

from __future__ import annotations

import time
from pathlib import Path

from conftest import read_json

from eva_missions.backend import Backend
from eva_missions.monitor import open_client_session


def test_kidnap_during_a_mission_is_reported_as_divergence(tmp_path: Path, eva_run) -> None:
    run = eva_run(
        "missions/route.yaml",
        "--max-time",
        "40",
        "--param",
        "route=[[2.75, -0.8], [3.5, 0.25]]",
        report=tmp_path,
        speed="2",
    )
    assert run.wait_for("skill_start")
    deadline = time.monotonic() + 10
    session = open_client_session(run.control, lambda: time.monotonic() > deadline)
    assert session is not None
    with session:
        backend = Backend(session)  # through the executive, which routes to the backend
        backend.liveliness.wait_alive(10)
        backend.call("kidnap", {"pose": [4.5, -2.0, 2.0]})
        backend.close()
    run.finish()
    events = read_json(tmp_path / "report.json")["events"]
    diverged = [e for e in events if e["type"] == "localisation_diverged"]
    assert diverged, [e["type"] for e in events][-20:]
