"""Request/response over zenoh queries, with a timeout on every call.

A call that finds no queryable at all returns at once in zenoh: that is reported as
``BackendMissing``; a queryable that does not answer in time is ``CallTimeout``.
``ConsolidationMode.NONE`` delivers the reply as soon as it arrives.

**Spinning.** A lockstep loop hands the turn back and forth: the executive waits while
the simulator steps, the simulator while the executive ticks, a millisecond or two each
way. Blocking for that long lets the (virtual) core go idle, and each wake-up then costs
more than the wait: measured on the 2-core CI machine, the simulator's own step took 1.5
ms per tick under ``eva run`` against 1.0 ms in a loop that never waits. Both sides of
lockstep therefore poll for up to ``lockstep_spin_s()`` (``spin_s``) before they block,
yielding the CPU between polls (``os.sched_yield``: on a busy machine the other runnable
work goes first, and the GIL is free for zenoh's callbacks). Free-running waits and every
other call block at once. ``EVA_LOCKSTEP_SPIN_S=0`` in the environment turns it off (a
machine where the CPU a wait burns matters more than the run's speed; the benchmark's
comparison).
"""

from __future__ import annotations

import json
import math
import os
import queue
import time
from collections.abc import Callable, Iterable, Mapping
from typing import Any, Protocol, TypeVar

import zenoh

from eva_missions import protocol
from eva_missions.transport.errors import BackendMissing, CallTimeout, RemoteError

DEFAULT_TIMEOUT_S = 2.0
# How long a lockstep wait polls before it blocks: longer than a step or a tick of the
# route takes (1-2 ms), short enough that a stalled peer costs little CPU.
LOCKSTEP_SPIN_S = 0.004
SPIN_ENV = "EVA_LOCKSTEP_SPIN_S"
MAX_SPIN_S = 0.1


def lockstep_spin_s() -> float:
    """How long a lockstep wait polls: ``$EVA_LOCKSTEP_SPIN_S`` seconds where it is set
    (0 to MAX_SPIN_S; 0 blocks at once), else LOCKSTEP_SPIN_S. ValueError (one line)
    for another value: the commands check it before they start."""
    text = os.environ.get(SPIN_ENV)
    if text is None or not text.strip():
        return LOCKSTEP_SPIN_S
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not 0.0 <= value <= MAX_SPIN_S:
        raise ValueError(f"{SPIN_ENV}={text!r}: seconds from 0 to {MAX_SPIN_S:g}")
    return value


class Declared(Protocol):
    """A zenoh entity a session declared (publisher, subscriber, queryable, token)."""

    def undeclare(self) -> None: ...


class RpcClient:
    def __init__(self, session: zenoh.Session, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        self._session = session
        self.timeout_s = timeout_s

    def call_raw(
        self,
        key: str,
        payload: bytes = b"",
        timeout_s: float | None = None,
        spin_s: float = 0.0,
    ) -> tuple[bytes, dict[str, Any]]:
        """Send one query; return the first reply's payload and its JSON attachment.
        ``spin_s``: poll that long for the reply before blocking (lockstep)."""
        timeout = self.timeout_s if timeout_s is None else timeout_s
        started = time.monotonic()
        replies = self._session.get(
            key,
            payload=payload,
            consolidation=zenoh.ConsolidationMode.NONE,
            target=zenoh.QueryTarget.BEST_MATCHING,
            timeout=timeout,
        )
        reply = _first_reply(replies, spin_s)
        if reply is not None:
            if reply.ok is None:
                error = reply.err.payload.to_bytes().decode(errors="replace")
                if error == "Timeout":  # zenoh's own answer when the timeout passes first
                    raise CallTimeout(f"{key}: no answer within {timeout:g} s")
                raise RemoteError(f"{key}: {error}")
            attachment = reply.ok.attachment
            meta = json.loads(attachment.to_bytes()) if attachment is not None else {}
            return reply.ok.payload.to_bytes(), meta
        if time.monotonic() - started >= timeout * 0.9:
            raise CallTimeout(f"{key}: no answer within {timeout:g} s")
        raise BackendMissing(f"{key}: no backend serves this key (is the backend running?)")

    def call(
        self,
        key: str,
        request: Mapping[str, Any] | None = None,
        timeout_s: float | None = None,
        spin_s: float = 0.0,
    ) -> dict[str, Any]:
        payload, _ = self.call_raw(key, protocol.encode(request or {}), timeout_s, spin_s)
        return protocol.decode(payload)


_T = TypeVar("_T")
_CLOSED = object()  # what a poll returns when nothing more will come


def spin_poll(poll: Callable[[], _T | None], spin_s: float) -> _T | None:
    """``poll()`` again and again for up to ``spin_s`` until it returns something (the
    lockstep spin of the module docstring); None when the time ran out. The CPU is
    yielded between polls."""
    deadline = time.monotonic() + spin_s
    while time.monotonic() < deadline:
        item = poll()
        if item is not None:
            return item
        os.sched_yield()
    return None


def _first_reply(replies: Any, spin_s: float) -> Any:
    """The first reply of a query's handler, or None once it closed without one; polled
    for up to ``spin_s``, then waited for."""

    def poll() -> Any:
        try:
            return replies.try_recv()
        except zenoh.ZError:  # closed and empty: no reply will come
            return _CLOSED

    reply = spin_poll(poll, spin_s) if spin_s > 0 else None
    if reply is _CLOSED:
        return None
    return reply if reply is not None else next(iter(replies), None)


_WAKE: tuple[str, Any] = ("", None)  # queued by Inbox.wake: not an item


class Inbox:
    """Queryables and subscribers whose callbacks only enqueue; one thread drains them.

    Each item is ``(name, query_or_sample)``. The owner replies to queries itself and
    calls ``query.drop()`` when done (replying later than the callback is allowed).
    :meth:`wake` ends a waiting :meth:`get` at once; it may be called from a signal
    handler (the queue is a ``queue.SimpleQueue``, whose ``put`` is reentrant).
    """

    def __init__(self, session: zenoh.Session) -> None:
        self._session = session
        self._queue: queue.SimpleQueue[tuple[str, Any]] = queue.SimpleQueue()
        self._entities: list[Declared] = []

    def serve(self, name: str, key: str) -> None:
        def enqueue(query: zenoh.Query) -> None:
            self._queue.put((name, query))

        self._entities.append(self._session.declare_queryable(key, enqueue))

    def listen(self, name: str, key: str) -> None:
        def enqueue(sample: zenoh.Sample) -> None:
            self._queue.put((name, sample))

        self._entities.append(self._session.declare_subscriber(key, enqueue))

    @property
    def pending(self) -> int:
        """Items waiting: a loop that is behind has heard from peers it has not read yet."""
        return self._queue.qsize()

    def get(self, timeout_s: float | None, spin_s: float = 0.0) -> tuple[str, Any] | None:
        """The next item, waiting up to ``timeout_s`` (None or 0: not at all), of which
        the first ``spin_s`` polling (lockstep; see the module docstring). None also when
        :meth:`wake` was called."""
        item = self._next(timeout_s, spin_s)
        return None if item is _WAKE else item

    def _next(self, timeout_s: float | None, spin_s: float) -> tuple[str, Any] | None:
        if spin_s > 0 and timeout_s:
            item = spin_poll(self._poll, min(spin_s, timeout_s))
            if item is not None:
                return item
            timeout_s -= spin_s
            if timeout_s <= 0:
                return None
        try:
            return self._queue.get(timeout=timeout_s) if timeout_s else self._queue.get_nowait()
        except queue.Empty:
            return None

    def _poll(self) -> tuple[str, Any] | None:
        try:
            return self._queue.get_nowait()
        except queue.Empty:
            return None

    def wake(self) -> None:
        """End the wait of a :meth:`get` now (or the next one's, if none waits)."""
        self._queue.put(_WAKE)

    def drain(self) -> Iterable[tuple[str, Any]]:
        while True:
            item = self.get(None)
            if item is None:
                return
            yield item

    def close(self) -> None:
        for entity in self._entities:
            entity.undeclare()
        self._entities.clear()


def request_of(query: zenoh.Query) -> dict[str, Any]:
    return protocol.decode(query.payload.to_bytes() if query.payload is not None else b"")


def reply(query: zenoh.Query, message: Mapping[str, Any]) -> None:
    query.reply(query.key_expr, protocol.encode(message))
    query.drop()


def reply_bytes(query: zenoh.Query, payload: bytes, meta: Mapping[str, Any]) -> None:
    query.reply(query.key_expr, payload, attachment=json.dumps(meta).encode())
    query.drop()


def reply_error(query: zenoh.Query, message: str) -> None:
    query.reply_err(message.encode())
    query.drop()
