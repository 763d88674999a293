"""Backend's skill-facing calls across a link that drops: with a reconnect grace, "no
backend serves this key" is retried until the link is back (as the ticks' calls are);
without one it fails at once. Seen in a loaded CI run: a dock goal sent while the link
lease had just expired failed the mission 'backend_lost' though the link came back in
0.6 s within a 20 s grace."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest

from eva_missions.backend import Backend
from eva_missions.transport.errors import BackendMissing, CallTimeout
from eva_missions.transport.session import open_session


class FlakyRpc:
    """Answers after ``missing`` calls found no backend (or ``timeouts`` timed out)."""

    def __init__(self, missing: int = 0, timeouts: int = 0) -> None:
        self.missing, self.timeouts, self.calls = missing, timeouts, 0

    def call(self, key: str, request: Any = None, timeout_s: float | None = None) -> dict:
        self.calls += 1
        if self.timeouts:
            self.timeouts -= 1
            raise CallTimeout(f"{key}: no answer")
        if self.missing:
            self.missing -= 1
            raise BackendMissing(f"{key}: no backend serves this key")
        return {"accepted": True, "ok": True}


@pytest.fixture
def session() -> Iterator[Any]:
    with open_session() as opened:
        yield opened


def _backend(session: Any, rpc: FlakyRpc, reconnect_s: float, events: list) -> Backend:
    backend = Backend(session, reconnect_s=reconnect_s, on_link=lambda e, d: events.append(e))
    backend.rpc = rpc  # type: ignore[assignment]
    return backend


def test_a_goal_sent_while_the_link_is_down_goes_once_it_is_back(session: Any) -> None:
    events: list[str] = []
    rpc = FlakyRpc(missing=3)
    backend = _backend(session, rpc, 5.0, events)
    goal_id, rejected = backend.send_goal("dock", {})
    assert rejected is None and goal_id.startswith("dock-")
    assert rpc.calls == 4 and events == ["link_lost", "link_restored"]
    assert backend.call("perception")["ok"]


def test_without_a_grace_the_call_fails_at_once(session: Any) -> None:
    backend = _backend(session, FlakyRpc(missing=1), 0.0, [])
    with pytest.raises(BackendMissing):
        backend.send_goal("dock", {})


def test_the_grace_ends_the_wait(session: Any) -> None:
    events: list[str] = []
    backend = _backend(session, FlakyRpc(missing=10**6), 0.5, events)
    started = time.monotonic()
    with pytest.raises(BackendMissing):
        backend.cancel_goal("dock", "dock-1")
    assert 0.5 <= time.monotonic() - started < 2.0 and events == ["link_lost"]


def test_a_call_that_timed_out_is_not_repeated(session: Any) -> None:
    """It may have been served: sending a goal twice could start it twice."""
    rpc = FlakyRpc(timeouts=1)
    backend = _backend(session, rpc, 5.0, [])
    with pytest.raises(CallTimeout):
        backend.send_goal("dock", {})
    assert rpc.calls == 1


def test_connect_rides_out_a_backend_whose_keys_lapse_after_its_token(session: Any) -> None:
    """A loaded CI run: the token was there, `srv/state` not for more than 2 s; the
    connect now retries within its own timeout, and still fails once that is spent."""
    backend = Backend(session)
    backend.liveliness.wait_alive = lambda timeout_s: True  # type: ignore[method-assign]
    backend.rpc = FlakyRpc(missing=60)  # type: ignore[assignment]  # 60 x 0.05 s = 3 s
    backend.connect(timeout_s=10.0)
    assert backend.rpc.calls == 62  # type: ignore[attr-defined]  # world_info, then state
    backend.close()
    gone = Backend(session)
    gone.liveliness.wait_alive = lambda timeout_s: True  # type: ignore[method-assign]
    gone.rpc = FlakyRpc(missing=10**6)  # type: ignore[assignment]
    started = time.monotonic()
    with pytest.raises(BackendMissing):
        gone.connect(timeout_s=3.0)
    assert 3.0 <= time.monotonic() - started < 4.5
    gone.close()


class LostReplyRpc:
    """Serves the first send_goal but its reply is lost (the link lapsed after the
    request arrived: zenoh ends the query with no reply); the retry finds the id known."""

    def __init__(self) -> None:
        self.known: set[str] = set()

    def call(self, key: str, request: Any = None, timeout_s: float | None = None) -> dict:
        goal_id = request["goal_id"]
        if goal_id not in self.known:
            self.known.add(goal_id)
            raise BackendMissing(f"{key}: no backend serves this key")
        return {"accepted": False, "reason": "duplicate_goal"}


def test_a_goal_whose_acceptance_was_lost_is_not_reported_a_duplicate(session: Any) -> None:
    """A loaded CI run: follow_route's navigate goal was accepted, the answer lost, the
    retry answered duplicate_goal and the skill failed with it."""
    events: list[str] = []
    backend = _backend(session, LostReplyRpc(), 5.0, events)  # type: ignore[arg-type]
    goal_id, rejected = backend.send_goal("navigate", {"pose": [1.0, 0.0, 0.0]})
    assert rejected is None and goal_id.startswith("navigate-")
    assert events == ["link_lost", "link_restored"]
