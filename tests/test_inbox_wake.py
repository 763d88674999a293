"""A stop ends a backend server's wait at once (``Inbox.wake``, ``BackendServer.stop``):
an idle lockstep simulator told to stop (the executive's SIGTERM after the mission) had
waited out its inbox's 0.1 s timeout first. Items queued before a wake still come, in
order; a wake from a signal handler works too."""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest
from conftest import VG12

from eva_backend.server import BackendServer
from eva_missions.transport.rpc import Inbox
from eva_missions.transport.session import free_loopback_endpoint, open_session
from sim_backend.driver import SimDriver
from sim_backend.simulator import Simulation
from sim_backend.world import load_world

LONG_S = 5.0  # a wait that a wake must cut short


@pytest.fixture
def session() -> Iterator[Any]:
    with open_session(listen=[free_loopback_endpoint()]) as opened:
        yield opened


def test_a_wake_ends_a_waiting_get_at_once(session: Any) -> None:
    inbox = Inbox(session)
    try:
        threading.Timer(0.05, inbox.wake).start()
        started = time.monotonic()
        assert inbox.get(LONG_S) is None
        assert time.monotonic() - started < LONG_S / 5
    finally:
        inbox.close()


def test_a_wake_from_a_signal_handler_ends_the_wait(session: Any) -> None:
    inbox = Inbox(session)
    previous = signal.signal(signal.SIGALRM, lambda *_: inbox.wake())
    try:
        signal.setitimer(signal.ITIMER_REAL, 0.05)
        started = time.monotonic()
        assert inbox.get(LONG_S) is None
        assert time.monotonic() - started < LONG_S / 5
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        inbox.close()


def test_items_queued_before_a_wake_still_come_in_order(session: Any) -> None:
    inbox = Inbox(session)
    inbox.listen("topic", "eva/test/wake")
    try:
        for i in range(3):
            session.put("eva/test/wake", str(i))
        deadline = time.monotonic() + LONG_S
        while inbox.pending < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        inbox.wake()
        got = [inbox.get(LONG_S) for _ in range(3)]
        assert [item[1].payload.to_bytes().decode() for item in got if item] == ["0", "1", "2"]
        assert inbox.get(LONG_S) is None  # then the wake, at once
    finally:
        inbox.close()


def test_stopping_a_server_wakes_its_loop_s_wait(session: Any) -> None:
    server = BackendServer(SimDriver(Simulation(load_world(VG12), seed=0)), session)
    server.stop()  # what the simulator's SIGTERM handler calls
    assert server.stop_event.is_set()
    started = time.monotonic()
    assert server.inbox.get(LONG_S) is None  # the loop's next wait ends at once
    assert time.monotonic() - started < LONG_S / 5


def test_a_serving_simulator_exits_cleanly_on_sigterm(
    tmp_path: Any, sim_process: Any, backend_of: Any
) -> None:
    # Its handler calls BackendServer.stop; that the exit is then quick is measured
    # (benchmarks/simulator.py, report and teardown), not timed here.
    truth = tmp_path / "truth.json"
    sim = sim_process(extra=("--truth", str(truth)))
    backend_of(sim)  # it serves, so its signal handlers are set
    started = time.monotonic()
    sim.process.send_signal(signal.SIGTERM)
    assert sim.process.wait(30.0) == 0
    assert time.monotonic() - started < 5.0  # no hang, on a loaded machine too
    assert truth.exists()
