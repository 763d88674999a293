"""Alerts an operator must see (alarm confirmed, intervention needed, lockdown, repeated
failures), kept until acknowledged, and an optional webhook that receives each one.

:class:`Alerts` is plain data the watcher persists. :class:`Webhook` posts each alert as
JSON (HTTP POST) from its own thread, retrying with back-off: the watcher's loop only
enqueues, so a slow or absent receiver never holds up the robot.
"""

from __future__ import annotations

import json
import queue
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from typing import Any
from urllib.parse import urlsplit

KINDS = (
    "alarm_confirmed",
    "intervention_needed",
    "lockdown",
    "repeated_failures",
    "state_write_failed",
    "watch_failed",
)
POST_TIMEOUT_S = 3.0


class Alerts:
    """The alert list: each alert has an ``id``, ``kind``, ``message``, ``at`` (watch clock,
    ISO UTC), ``t`` (backend seconds) and ``acknowledged`` (None or who and when)."""

    def __init__(
        self,
        items: list[dict[str, Any]] | None = None,
        on_new: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.items: list[dict[str, Any]] = list(items or [])
        self.on_new = on_new

    def raise_alert(
        self, kind: str, message: str, at: str, t: float, **detail: Any
    ) -> dict[str, Any]:
        alert = {
            "id": len(self.items) + 1,
            "kind": kind,
            "message": message,
            "at": at,
            "t": round(t, 3),
            "detail": detail,
            "acknowledged": None,
        }
        self.items.append(alert)
        if self.on_new is not None:
            self.on_new(alert)
        return alert

    def acknowledge(self, alert_id: int | None, by: str, at: str) -> list[int]:
        """Acknowledge one alert (or all open ones when ``alert_id`` is None); returns the
        ids acknowledged. Raises KeyError for an unknown id."""
        if alert_id is not None and not any(a["id"] == alert_id for a in self.items):
            raise KeyError(alert_id)
        done = []
        for alert in self.items:
            if alert["acknowledged"] is None and alert_id in (None, alert["id"]):
                alert["acknowledged"] = {"by": by, "at": at}
                done.append(alert["id"])
        return done

    def open(self) -> list[dict[str, Any]]:
        return [a for a in self.items if a["acknowledged"] is None]


def check_webhook_url(url: str) -> str:
    """The URL if it is http(s) with a host; ValueError otherwise."""
    try:
        parts = urlsplit(url)
        port_ok = parts.port is None or parts.port > 0  # reading it checks it too
    except ValueError as exc:  # "Invalid IPv6 URL", a port that is no number
        raise ValueError(f"--webhook '{url}': not a URL ({exc})") from None
    if parts.scheme not in ("http", "https") or not parts.hostname or not port_ok:
        raise ValueError(f"--webhook '{url}': expected an http:// or https:// URL")
    return url


class Webhook:
    """POST each alert to ``url`` from a thread; retried ``attempts`` times with back-off.

    Deliveries are recorded in ``log`` (``{id, attempts, ok, error}``) for watch.json."""

    def __init__(self, url: str, attempts: int = 5, backoff_s: float = 0.5) -> None:
        self.url = check_webhook_url(url)
        self.attempts = attempts
        self.backoff_s = backoff_s
        self.log: list[dict[str, Any]] = []
        self._queue: queue.Queue[dict[str, Any] | None] = queue.Queue()
        self._current: dict[str, Any] | None = None  # the alert being delivered
        self._thread = threading.Thread(target=self._run, name="eva-webhook", daemon=True)
        self._thread.start()

    def send(self, alert: dict[str, Any]) -> None:
        self._queue.put(dict(alert))

    def close(self, timeout_s: float = 5.0) -> None:
        """Deliver what is queued (within ``timeout_s``), then stop the thread. What is
        still undelivered then is logged so (``ok`` false): the record says so, and a
        restarted watch sends it again."""
        self._queue.put(None)
        self._thread.join(timeout_s)
        if not self._thread.is_alive():
            return
        left = [self._current] if self._current is not None else []
        while True:
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                break
            if item is not None:
                left.append(item)
        for alert in left:
            self.log.append(
                {"id": alert["id"], "attempts": None, "ok": False, "error": "watch ended first"}
            )

    def _run(self) -> None:
        while True:
            alert = self._queue.get()
            if alert is None:
                return
            self._current = alert
            self.log.append(self._deliver(alert))
            self._current = None

    def _deliver(self, alert: dict[str, Any]) -> dict[str, Any]:
        body = json.dumps({"source": "eva watch", "alert": alert}).encode()
        error = None
        for attempt in range(1, self.attempts + 1):
            headers = {
                "Content-Type": "application/json",
                # the same alert may come twice (a reply slower than POST_TIMEOUT_S, a
                # restart): this names it for the receiver to drop the repeat
                "Idempotency-Key": f"eva-alert-{alert['id']}-{alert.get('at', '')}",
            }
            request = urllib.request.Request(self.url, data=body, headers=headers, method="POST")
            try:
                with urllib.request.urlopen(request, timeout=POST_TIMEOUT_S) as response:
                    if 200 <= response.status < 300:
                        return {"id": alert["id"], "attempts": attempt, "ok": True, "error": None}
                    error = f"HTTP {response.status}"
            except urllib.error.HTTPError as exc:
                error = f"HTTP {exc.code}"
            except (urllib.error.URLError, OSError) as exc:
                error = str(getattr(exc, "reason", exc))
            time.sleep(self.backoff_s * 2 ** (attempt - 1))
        return {"id": alert["id"], "attempts": self.attempts, "ok": False, "error": error}
