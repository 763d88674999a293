"""The executive dead-man: a robot whose executive disappeared must not drive on.

Every executive declares a liveliness token ``eva/<robot>/executive/<owner>`` and names
itself as ``owner`` in its goals and its ``state``/``step`` requests. An owner is lost

* when its token goes away: the process died (its TCP link closes at once) or hung
  (Zenoh's 1 s link lease expires), or
* in free-running mode, when it has sent nothing for ``lease_s`` wall seconds while it
  owns a running goal (a live session whose executive loop is stuck).

The server then applies the driver's policy: ``stop`` (the default) cancels the owner's
goals with reason ``executive_lost`` and halts the robot; ``finish_goal`` lets the
running goal end on its own. Either way the decision is logged and kept in the server's
events. In lockstep mode nothing moves without requests, so silence alone is harmless.
"""

from __future__ import annotations

import queue
import time

import zenoh

from eva_missions.protocol import Keys

DEFAULT_LEASE_S = 2.0
POLICIES = ("stop", "finish_goal")


class ExecutiveDeadman:
    def __init__(self, session: zenoh.Session, keys: Keys, lease_s: float, lockstep: bool) -> None:
        if not lease_s > 0:
            raise ValueError("the executive lease must be > 0 s")
        self._session = session
        self._prefix = keys.key("executive")
        self._lease_s = lease_s
        self._lockstep = lockstep
        self._events: queue.Queue[tuple[str, bool]] = queue.Queue()
        self._subscriber: zenoh.Subscriber[None] | None = None
        self._alive: set[str] = set()
        self._heard: dict[str, float] = {}
        self._reported: set[str] = set()

    def start(self) -> None:
        self._subscriber = self._session.liveliness().declare_subscriber(
            f"{self._prefix}/*", self._on_token, history=True
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        owner = str(sample.key_expr).rsplit("/", 1)[-1]
        self._events.put((owner, sample.kind == zenoh.SampleKind.PUT))

    def close(self) -> None:
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None

    def heard(self, owner: object) -> None:
        """A request from ``owner`` arrived (anything that names itself counts)."""
        if isinstance(owner, str) and owner:
            self._heard[owner] = time.monotonic()
            self._reported.discard(owner)

    def lost_owners(self, active_owner: str | None = None) -> list[tuple[str, str]]:
        """Owners lost since the last call, each once: ``[(owner, why)]``."""
        lost: list[tuple[str, str]] = []
        while True:
            try:
                owner, alive = self._events.get_nowait()
            except queue.Empty:
                break
            if alive:
                self._alive.add(owner)
                self._reported.discard(owner)
            elif owner in self._alive:
                self._alive.discard(owner)
                lost.append((owner, "liveliness lost"))
        if not self._lockstep and active_owner is not None:
            last = self._heard.get(active_owner)
            if last is not None and time.monotonic() - last > self._lease_s:
                lost.append((active_owner, f"silent for more than {self._lease_s:g} s"))
        fresh = [(o, why) for o, why in lost if o not in self._reported]
        self._reported.update(o for o, _ in fresh)
        return fresh
