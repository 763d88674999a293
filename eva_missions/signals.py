"""Stopping on SIGINT and SIGTERM without an exception raised at a random point.

Python's default SIGINT handler raises KeyboardInterrupt wherever the main thread is,
inside a Zenoh call or halfway through closing a session included. The commands that
run until the user stops them install a handler that only *asks* to stop; their loops
look at the request between steps and leave through their normal clean-up.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
from types import FrameType
from typing import Any

Handler = Callable[[int, FrameType | None], Any] | int | None
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def cancel_on_signals(cancel: Callable[[], object]) -> dict[signal.Signals, Handler]:
    """SIGINT and SIGTERM call ``cancel``; returns the previous handlers for restore_signals."""
    return {sig: signal.signal(sig, lambda *_: cancel()) for sig in STOP_SIGNALS}


def restore_signals(previous: dict[signal.Signals, Handler]) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)
