"""The console's HTTP/1.1 protocol: uvicorn's h11 protocol with a deadline on headers.

uvicorn closes an idle keep-alive connection after ``timeout_keep_alive``, but it waits
for ever for the headers of a request, and any byte restarts its idle timer: a client
that sends one header byte every few seconds (slowloris) holds a connection, and about a
thousand of them use every file descriptor, before any token is checked. Here each
request's headers must be complete within ``HEADER_TIMEOUT_S`` of the connection (or of
the previous response), whatever arrives meanwhile; else the connection is closed. A
browser sends its headers in one packet. The deadline ends once a request's headers are
in (its body, a long answer and a WebSocket run on without it).
"""

from __future__ import annotations

import asyncio
import resource

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

HEADER_TIMEOUT_S = 5.0


class GuardedH11Protocol(H11Protocol):
    """:class:`H11Protocol` that closes a connection whose request headers are late."""

    _header_deadline: asyncio.TimerHandle | None = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm()

    def handle_events(self) -> None:
        super().handle_events()
        if self.conn.their_state is not h11.IDLE:  # a request's headers are in
            self._disarm()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm()  # the next request on this keep-alive connection

    def connection_lost(self, exc: Exception | None) -> None:
        self._disarm()
        super().connection_lost(exc)

    def _arm(self) -> None:
        self._disarm()
        self._header_deadline = self.loop.call_later(HEADER_TIMEOUT_S, self._headers_late)

    def _disarm(self) -> None:
        if self._header_deadline is not None:
            self._header_deadline.cancel()
            self._header_deadline = None

    def _headers_late(self) -> None:
        self._header_deadline = None
        if self.conn.their_state is h11.IDLE and not self.transport.is_closing():
            self.transport.close()


def raise_open_file_limit() -> None:
    """Raise this process's soft limit on open files to its hard limit (as servers do):
    each browser tab holds a few connections, and the default soft limit is often 1024."""
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if hard == resource.RLIM_INFINITY or soft < hard:
        target = hard if hard != resource.RLIM_INFINITY else max(soft, 65536)
        try:
            resource.setrlimit(resource.RLIMIT_NOFILE, (target, hard))
        except (ValueError, OSError):
            pass  # a container may refuse: the default stays
