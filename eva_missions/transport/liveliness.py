"""Watch a peer's liveliness token: the backend declares one, the executive watches it."""

from __future__ import annotations

import queue
import time
from collections.abc import Callable

import zenoh


class LivelinessWatch:
    """Tracks whether a token is alive. Callbacks only enqueue (and call ``on_change``,
    which must be as brief: it wakes a waiter); ``poll()`` applies them."""

    def __init__(
        self, session: zenoh.Session, key: str, on_change: Callable[[], None] | None = None
    ) -> None:
        self._events: queue.Queue[bool] = queue.Queue()

        def changed(sample: zenoh.Sample) -> None:
            self._events.put(sample.kind == zenoh.SampleKind.PUT)
            if on_change is not None:
                on_change()

        self._subscriber = session.liveliness().declare_subscriber(key, changed, history=True)
        self.alive = False
        self.seen = False  # the token was alive at least once
        self.lost = False  # it was alive and then went away

    def poll(self) -> bool:
        """Apply pending events; return ``alive``."""
        while True:
            try:
                alive = self._events.get_nowait()
            except queue.Empty:
                return self.alive
            self.alive = alive
            self.seen = self.seen or alive
            self.lost = self.lost or (self.seen and not alive)

    def wait_alive(self, timeout_s: float) -> bool:
        """Block until the token is alive or ``timeout_s`` wall seconds have passed."""
        deadline = time.monotonic() + timeout_s
        while not self.poll():
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            try:
                self._events.put(self._events.get(timeout=remaining))
            except queue.Empty:
                return False
        return True

    def close(self) -> None:
        self._subscriber.undeclare()
