"""Lockstep waits poll for a moment before they block (eva_missions.transport.rpc,
"Spinning"): answers that zenoh's callbacks queue while both sides poll still come, in
order; a missing or silent peer still fails as before; a wait still ends at its timeout.
That the poll makes lockstep faster is measured, not tested (benchmarks/simulator.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from eva_missions import protocol
from eva_missions.transport.errors import BackendMissing, CallTimeout
from eva_missions.transport.rpc import (
    LOCKSTEP_SPIN_S,
    SPIN_ENV,
    Inbox,
    RpcClient,
    lockstep_spin_s,
    reply,
    spin_poll,
)
from eva_missions.transport.session import free_loopback_endpoint, open_session

SPIN_S = 0.05  # long enough that every answer below comes while the wait still polls


@pytest.fixture
def session() -> Iterator[Any]:
    with open_session(listen=[free_loopback_endpoint()]) as opened:
        yield opened


def test_spin_poll_returns_the_first_item_polled_or_none_at_its_deadline() -> None:
    polls = iter([None, None, "answer", "later"])
    assert spin_poll(lambda: next(polls), 5.0) == "answer"
    assert next(polls) == "later"  # no poll after the one that answered
    started = time.monotonic()
    assert spin_poll(lambda: None, 0.02) is None
    assert 0.02 <= time.monotonic() - started < 2.0


def test_the_spin_is_a_few_milliseconds() -> None:
    # Longer than a step or a tick (1-2 ms), short enough to cost little when stalled.
    assert 0.001 <= LOCKSTEP_SPIN_S <= 0.01


def test_the_environment_sets_or_turns_off_the_spin(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(SPIN_ENV, raising=False)
    assert lockstep_spin_s() == LOCKSTEP_SPIN_S
    monkeypatch.setenv(SPIN_ENV, "0")
    assert lockstep_spin_s() == 0.0
    monkeypatch.setenv(SPIN_ENV, "0.002")
    assert lockstep_spin_s() == 0.002
    for bad in ("fast", "-1", "nan", "5"):
        monkeypatch.setenv(SPIN_ENV, bad)
        with pytest.raises(ValueError, match=SPIN_ENV):
            lockstep_spin_s()


@pytest.mark.parametrize("command", [["eva_missions.cli", "run"], ["sim_backend"]])
def test_a_bad_spin_setting_is_bad_input(command: list[str], tmp_path: Any) -> None:
    args = ["missions/route.yaml", "--report", str(tmp_path / "r")] if "run" in command else []
    done = subprocess.run(
        [sys.executable, "-m", *command, *args],
        env={**os.environ, SPIN_ENV: "fast"},
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and SPIN_ENV in lines[0] and "Traceback" not in done.stderr
    assert not (tmp_path / "r").exists()  # nothing ran


def test_a_spinning_call_gets_the_answer_served_from_zenoh_callbacks(session: Any) -> None:
    inbox = Inbox(session)
    inbox.serve("srv:echo", "eva/test/echo")
    stop = threading.Event()

    def serve() -> None:
        while not stop.is_set():
            item = inbox.get(0.05, spin_s=SPIN_S)
            if item is not None:
                _, query = item
                reply(query, {"n": query.payload.to_bytes().decode()})

    server = threading.Thread(target=serve)
    server.start()
    try:
        rpc = RpcClient(session, timeout_s=2.0)
        answers = [rpc.call_raw("eva/test/echo", str(i).encode(), spin_s=SPIN_S) for i in range(50)]
    finally:
        stop.set()
        server.join(5.0)
        inbox.close()
    assert [protocol.decode(payload)["n"] for payload, _ in answers] == [str(i) for i in range(50)]


def test_a_spinning_call_with_nobody_serving_fails_at_once(session: Any) -> None:
    rpc = RpcClient(session, timeout_s=2.0)
    started = time.monotonic()
    with pytest.raises(BackendMissing):
        rpc.call_raw("eva/test/nobody", spin_s=SPIN_S)
    assert time.monotonic() - started < 0.5  # not the 2 s timeout


def test_a_spinning_call_to_a_silent_server_still_times_out(session: Any) -> None:
    inbox = Inbox(session)
    inbox.serve("srv:silent", "eva/test/silent")  # queued, never answered
    try:
        rpc = RpcClient(session)
        started = time.monotonic()
        with pytest.raises(CallTimeout):
            rpc.call_raw("eva/test/silent", timeout_s=0.3, spin_s=SPIN_S)
        assert 0.25 < time.monotonic() - started < 2.0
    finally:
        inbox.close()


def test_a_spinning_inbox_wait_ends_at_its_timeout(session: Any) -> None:
    inbox = Inbox(session)
    try:
        started = time.monotonic()
        assert inbox.get(0.1, spin_s=SPIN_S) is None
        waited = time.monotonic() - started
        assert 0.09 < waited < 1.0
        started = time.monotonic()
        assert inbox.get(0.01, spin_s=SPIN_S) is None  # a spin longer than the timeout
        assert time.monotonic() - started < 0.5
    finally:
        inbox.close()
