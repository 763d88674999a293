"""A free-running backend's clock (eva_missions.transport.clock_watch): a wait for a time
ends when a sample reaches it, at a nudge, or at its timeout, and not at every sample; an
executive advancing against a real free-running simulator wakes a few times a tick, not
at each of the clock's samples."""

from __future__ import annotations

import threading
import time
from typing import Any

from eva_missions.transport.clock_watch import ClockWatch


def _feed(clock: ClockWatch, times: list[float], period_s: float) -> threading.Thread:
    def run() -> None:
        for t in times:
            time.sleep(period_s)
            clock.heard(t)

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_a_time_already_heard_needs_no_wait() -> None:
    clock = ClockWatch()
    assert not clock.reached(0.0) and clock.latest is None
    clock.heard(2.0)
    started = time.monotonic()
    assert clock.wait_for(2.0, 5.0) and clock.wait_for(1.5, 5.0)
    assert time.monotonic() - started < 0.5


def test_samples_before_the_target_do_not_end_the_wait() -> None:
    clock = ClockWatch()
    feeder = _feed(clock, [0.1 * k for k in range(1, 10)], 0.02)  # 0.1 .. 0.9, in 0.18 s
    started = time.monotonic()
    assert not clock.wait_for(1.0, 0.6)
    assert time.monotonic() - started >= 0.6
    feeder.join(5.0)
    assert clock.latest is not None and abs(clock.latest - 0.9) < 1e-9
    assert time.monotonic() - clock.heard_at < 1.0


def test_the_sample_that_reaches_the_target_ends_the_wait() -> None:
    clock = ClockWatch()
    feeder = _feed(clock, [0.5, 0.99, 1.0, 1.05], 0.05)
    started = time.monotonic()
    assert clock.wait_for(1.0, 5.0)
    assert 0.1 <= time.monotonic() - started < 2.0  # after the third sample, long before 5 s
    feeder.join(5.0)


def test_a_nudge_ends_the_wait_without_the_time() -> None:
    clock = ClockWatch()
    threading.Timer(0.1, clock.nudge).start()
    started = time.monotonic()
    assert not clock.wait_for(1.0, 5.0)
    assert time.monotonic() - started < 2.0


def test_forgotten_samples_no_longer_count() -> None:
    clock = ClockWatch()
    clock.heard(3.0)
    clock.forget()
    assert not clock.wait_for(3.0, 0.05)
    clock.heard(3.1)
    assert clock.wait_for(3.0, 0.05)


def test_an_advance_on_a_free_running_simulator_wakes_a_few_times_not_per_sample(
    sim_process: Any, backend_of: Any
) -> None:
    # At 5x the simulator publishes its clock every 10 ms of wall time: 40 samples in a
    # 2 s advance, each of which used to wake the executive's wait.
    backend = backend_of(sim_process(speed="5"))
    waits: list[float] = []
    wait_for = backend._clock.wait_for

    def counted(target: float, timeout_s: float) -> bool:
        waits.append(target)
        return bool(wait_for(target, timeout_s))

    backend._clock.wait_for = counted
    start = backend.time
    backend.advance(2.0)
    assert backend.time >= start + 2.0 - 1e-6
    assert 1 <= len(waits) <= 4, waits  # one, or one per CLOCK_STALL_S on a loaded machine
