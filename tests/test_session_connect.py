"""An executive opens its session before the backend it spawned listens: the link must
come up within a few tens of milliseconds of the backend's listener, not at zenoh's own
first retry a second later (that second was most of `eva run`'s start-up)."""

from __future__ import annotations

import json
import queue
import time

from eva_missions.transport.session import (
    CONNECT_RETRY,
    DEFAULT_ENDPOINT,
    free_loopback_endpoint,
    open_session,
    session_config,
)

# zenoh's default next try is 1 s after the first: a backend listening as the open
# returns is linked ~0.5 s later (0.49 measured), with CONNECT_RETRY in 0.01-0.02 s.
# The margin is for a loaded machine.
LINK_WITHIN_S = 0.3
# A router's open (an executive with its control endpoint) waited out zenoh's scouting
# delay, 0.5 s, though scouting is off; it now returns in a few milliseconds.
OPEN_WITHIN_S = 0.25


def test_a_session_links_soon_after_its_peer_starts_listening() -> None:
    endpoint = free_loopback_endpoint()
    seen: queue.Queue[float] = queue.Queue()
    with open_session(connect=[endpoint], fast_retry=True) as executive:  # nothing listens yet
        watch = executive.liveliness().declare_subscriber(
            "eva/test/alive", lambda s: seen.put(time.monotonic())
        )
        try:
            with open_session(listen=[endpoint]) as backend:
                listening = time.monotonic()
                token = backend.liveliness().declare_token("eva/test/alive")
                try:
                    linked = seen.get(timeout=5.0)
                finally:
                    token.undeclare()
        finally:
            watch.undeclare()
    assert linked - listening < LINK_WITHIN_S


def test_the_retry_starts_short_and_backs_off_to_a_second() -> None:
    assert CONNECT_RETRY["period_init_ms"] <= 50
    assert CONNECT_RETRY["period_max_ms"] == 1000  # a lost remote router: once a second
    fast = session_config(connect=[DEFAULT_ENDPOINT], fast_retry=True)
    assert json.loads(fast.get_json("connect/retry")) == CONNECT_RETRY
    # Every other link keeps zenoh's own schedule.
    plain = session_config(connect=[DEFAULT_ENDPOINT])
    assert json.loads(plain.get_json("connect/retry")) is None


def test_an_executive_router_session_opens_without_the_scouting_delay() -> None:
    backend_endpoint, control_endpoint = free_loopback_endpoint(), free_loopback_endpoint()
    with open_session(listen=[backend_endpoint]):
        for connect in ([backend_endpoint], [free_loopback_endpoint()]):  # up, not up yet
            started = time.monotonic()
            with open_session(
                listen=[control_endpoint], connect=connect, mode="router", fast_retry=True
            ):
                opened = time.monotonic() - started
            assert opened < OPEN_WITHIN_S, (connect, opened)
