"""Request/response over zenoh queries, with a timeout on every call.

A call that finds no queryable at all returns at once in zenoh: that is reported as
``BackendMissing``; a queryable that does not answer in time is ``CallTimeout``.
``ConsolidationMode.NONE`` delivers the reply as soon as it arrives.
"""

from __future__ import annotations

import json
import queue
import time
from collections.abc import Iterable, Mapping
from typing import Any, Protocol

import zenoh

from eva_missions import protocol
from eva_missions.transport.errors import BackendMissing, CallTimeout, RemoteError

DEFAULT_TIMEOUT_S = 2.0


class Declared(Protocol):
    """A zenoh entity a session declared (publisher, subscriber, queryable, token)."""

    def undeclare(self) -> None: ...


class RpcClient:
    def __init__(self, session: zenoh.Session, timeout_s: float = DEFAULT_TIMEOUT_S) -> None:
        self._session = session
        self.timeout_s = timeout_s

    def call_raw(
        self, key: str, payload: bytes = b"", timeout_s: float | None = None
    ) -> tuple[bytes, dict[str, Any]]:
        """Send one query; return the first reply's payload and its JSON attachment."""
        timeout = self.timeout_s if timeout_s is None else timeout_s
        started = time.monotonic()
        replies = self._session.get(
            key,
            payload=payload,
            consolidation=zenoh.ConsolidationMode.NONE,
            target=zenoh.QueryTarget.BEST_MATCHING,
            timeout=timeout,
        )
        for reply in replies:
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
        self, key: str, request: Mapping[str, Any] | None = None, timeout_s: float | None = None
    ) -> dict[str, Any]:
        payload, _ = self.call_raw(key, protocol.encode(request or {}), timeout_s)
        return protocol.decode(payload)


class Inbox:
    """Queryables and subscribers whose callbacks only enqueue; one thread drains them.

    Each item is ``(name, query_or_sample)``. The owner replies to queries itself and
    calls ``query.drop()`` when done (replying later than the callback is allowed).
    """

    def __init__(self, session: zenoh.Session) -> None:
        self._session = session
        self._queue: queue.Queue[tuple[str, Any]] = queue.Queue()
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

    def get(self, timeout_s: float | None) -> tuple[str, Any] | None:
        try:
            return self._queue.get(timeout=timeout_s) if timeout_s else self._queue.get_nowait()
        except queue.Empty:
            return None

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
