"""A driver's faults on the backend SDK: they end the goal or lose one reading, never the
backend; the driver's words for a failed goal reach the mission's report; a goal the
server refuses itself preempts nothing. A real server process (``tests/toy_driver.py``)
over zenoh, and the executive's own client."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from conftest import ROOT, read_json

from eva_missions import protocol
from eva_missions.backend import Backend
from eva_missions.transport.session import free_loopback_endpoint, open_session

TOY = ROOT / "tests" / "toy_driver.py"


class ToyProcess:
    def __init__(self, fault: str) -> None:
        self.endpoint = free_loopback_endpoint()
        self.process = subprocess.Popen(
            [sys.executable, str(TOY), self.endpoint],
            cwd=ROOT,
            env={**os.environ, "TOY_FAULT": fault},
            stderr=subprocess.PIPE,
            text=True,
        )

    def stop(self) -> str:
        """Stop it; its log (stderr)."""
        if self.process.poll() is None:
            self.process.terminate()
        try:
            _, stderr = self.process.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            _, stderr = self.process.communicate()
        return stderr


@pytest.fixture
def toy() -> Iterator:
    """``toy(fault)``: a served toy driver and a client connected to it."""
    opened: list[tuple[ToyProcess, object, Backend]] = []

    def start(fault: str = "") -> tuple[ToyProcess, Backend]:
        proc = ToyProcess(fault)
        session = open_session(connect=[proc.endpoint])
        backend = Backend(session)
        opened.append((proc, session, backend))
        backend.connect(20.0)
        return proc, backend

    yield start
    for proc, session, backend in opened:
        backend.close()
        session.close()  # type: ignore[attr-defined]
        proc.stop()


def _advance(backend: Backend, seconds: float) -> dict:
    snapshot: dict = {}
    for _ in range(round(seconds / 0.1)):
        snapshot = backend.advance(0.1)
    return snapshot


def test_a_goal_the_server_refuses_preempts_nothing(toy) -> None:
    _, backend = toy()
    goal_id, rejection = backend.send_goal("navigate", {"pose": [2.0, 0.0, 0.0]})
    assert rejection is None
    _advance(backend, 1.0)
    _, refused = backend.send_goal("dock", {})  # not this robot's: unsupported
    assert refused == "unsupported"
    snapshot = _advance(backend, 0.5)
    assert backend.goal_status(goal_id)["status"] == protocol.EXECUTING
    assert snapshot["velocity"]["linear"] > 0.2  # still driving


def test_a_poll_of_the_wrong_type_ends_the_goal_not_the_backend(toy) -> None:
    proc, backend = toy("poll_dict")
    goal_id, rejection = backend.send_goal("navigate", {"pose": [2.0, 0.0, 0.0]})
    assert rejection is None
    _advance(backend, 0.3)
    record = backend.goal_status(goal_id)
    assert record["status"] == protocol.ABORTED
    assert record["result"]["reason"] == "driver_error"
    assert "poll() returned dict, not Progress" in record["result"]["message"]
    _advance(backend, 0.5)  # the backend still serves
    assert proc.process.poll() is None
    assert "the driver's poll() failed" in proc.stop()  # logged, with its traceback


def test_a_sensor_that_fails_loses_its_reading_not_the_backend(toy) -> None:
    proc, backend = toy("sensors")
    with open_session(connect=[proc.endpoint]) as listener:
        heard: list[bytes] = []
        subscriber = listener.declare_subscriber(
            backend.keys.key("battery"), lambda sample: heard.append(sample.payload.to_bytes())
        )
        try:
            goal_id, rejection = backend.send_goal("navigate", {"pose": [1.0, 0.0, 0.0]})
            assert rejection is None
            snapshot = _advance(backend, 6.0)
        finally:
            subscriber.undeclare()
    assert snapshot["gas"] is None and snapshot["battery"] is None
    assert backend.goal_status(goal_id)["status"] == protocol.SUCCEEDED
    assert heard == []  # nothing half-built went out
    log = proc.stop()
    assert log.count("driver fault in battery()") == 1  # once, not every step
    assert "driver fault in gas()" in log


def test_the_drivers_words_for_a_failed_goal_reach_the_report(toy, tmp_path: Path) -> None:
    proc, _ = toy("poll_raises")
    mission = tmp_path / "go.yaml"
    mission.write_text("mission: go\nroot:\n  navigate: {goal: [2.0, 0.0]}\n")
    started = time.monotonic()
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "run",
            str(mission),
            "--connect",
            proc.endpoint,
            "--report",
            str(tmp_path / "report"),
            "--control",
            "none",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 1, result.stderr
    assert "FAILURE (driver_error: RuntimeError: toy: motor controller fault)" in result.stdout
    failure = read_json(tmp_path / "report" / "report.json")["cause"]
    assert failure["reason"] == "driver_error" and "motor controller" in failure["detail"]
    assert time.monotonic() - started < 30
