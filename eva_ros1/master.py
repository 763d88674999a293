"""Watching the ROS master: a process whose master is gone must say so within 2 s."""

from __future__ import annotations

import http.client
import threading
import xmlrpc.client
from collections.abc import Callable
from typing import Any

CALL_TIMEOUT_S = 0.5


class _TimeoutTransport(xmlrpc.client.Transport):
    def __init__(self, timeout_s: float) -> None:
        super().__init__()
        self._timeout_s = timeout_s

    def make_connection(self, host: tuple[str, dict[str, str]] | str) -> http.client.HTTPConnection:
        connection = super().make_connection(host)
        connection.timeout = self._timeout_s
        return connection


def master_reachable(uri: str, caller: str = "/eva", timeout_s: float = CALL_TIMEOUT_S) -> bool:
    """Whether the ROS master at ``uri`` answers ``getPid`` within ``timeout_s``."""
    proxy = xmlrpc.client.ServerProxy(uri, transport=_TimeoutTransport(timeout_s))
    try:
        answer: Any = proxy.getPid(caller)  # [code, status message, pid]; ValueError if not
        code, _, _ = answer
        return code == 1
    except (OSError, xmlrpc.client.Error, http.client.HTTPException, ValueError):
        return False


class MasterWatch:
    """Calls ``on_lost`` once, from its own thread, when the master stops answering
    (two failed checks in a row, ``period_s`` apart)."""

    def __init__(self, uri: str, on_lost: Callable[[], None], period_s: float = 0.3) -> None:
        self.uri = uri
        self._on_lost = on_lost
        self._period_s = period_s
        self._stop = threading.Event()
        self.lost = False
        self._thread = threading.Thread(target=self._run, name="ros-master-watch", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        failures = 0
        while not self._stop.wait(self._period_s):
            failures = 0 if master_reachable(self.uri) else failures + 1
            if failures >= 2:
                self.lost = True
                self._on_lost()
                return

    def stop(self) -> None:
        self._stop.set()
