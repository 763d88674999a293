"""The return home that never gives up silently.

Going home is two steps: a drive (a ``return_to_dock {charge: false}`` mission run by the
watcher) and a charge (a ``dock`` goal the watcher holds). The robot is *home* only when
the backend says so: its pose within :data:`DOCK_RADIUS_M` of the dock and the dock
accepted it (charging, or charged to the level asked). Any failure (drive failed, dock
refused, not at the dock) waits a back-off (doubling, capped) and tries again, for as long
as it takes; after ``attempts`` failures in a row the robot is ``intervention_needed``
(the watcher raises an alert) while it keeps trying. A verified home clears it.

:class:`Homing` is the state machine alone; the watcher starts the runs and goals.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from eva_missions.protocol import Snapshot

DOCK_RADIUS_M = 0.3  # the simulator's and the dock action's own radius
BACKOFF_S = 10.0  # first wait after a failure (backend seconds), doubled each time
BACKOFF_CAP_S = 300.0

IDLE, DRIVE, CHARGE, HOME, WAIT = "idle", "driving", "charging", "home", "waiting"


def at_dock(snapshot: Snapshot, dock: list[float] | None) -> bool:
    """The backend's pose estimate is on the dock."""
    if not dock:
        return False
    pose: Mapping[str, Any] = snapshot.get("pose") or {}
    return math.hypot(float(pose.get("x", 1e9)) - dock[0], float(pose.get("y", 1e9)) - dock[1]) <= (
        DOCK_RADIUS_M
    )


@dataclass
class Homing:
    attempts: int = 3  # failures in a row before intervention_needed
    state: str = IDLE
    reason: str | None = None  # why the robot is going home (round_done, lockdown, battery)
    charge_to: float = 1.0
    failures: int = 0
    intervention_needed: bool = False
    retry_at: float = 0.0
    last_failure: str | None = None
    history: list[dict[str, Any]] = field(default_factory=list)

    def to_record(self) -> dict[str, Any]:
        return {
            "state": self.state,
            "reason": self.reason,
            "charge_to": self.charge_to,
            "failures": self.failures,
            "intervention_needed": self.intervention_needed,
            "last_failure": self.last_failure,
        }

    def restore(self, record: dict[str, Any]) -> None:
        """After a restart: the failures and intervention_needed; the watcher then sends
        the robot home again (a drive of its own, reason ``restart``)."""
        self.failures = int(record.get("failures", 0))
        self.intervention_needed = bool(record.get("intervention_needed", False))
        self.last_failure = record.get("last_failure")
        self.charge_to = float(record.get("charge_to", 1.0))

    @property
    def active(self) -> bool:
        return self.state in (DRIVE, CHARGE, WAIT)

    def go(self, reason: str, charge_to: float, now: float) -> None:
        """Start (or restart) going home."""
        self.reason = reason
        self.charge_to = charge_to
        self.state = DRIVE
        self.retry_at = now

    def stop(self) -> None:
        """Something else needs the robot (an alarm response): it comes back to this later."""
        self.state = IDLE

    def failed(self, now: float, why: str) -> bool:
        """A try failed; returns True when the robot has just become intervention_needed."""
        self.failures += 1
        self.last_failure = why
        self.state = WAIT
        self.retry_at = now + min(BACKOFF_S * 2 ** (self.failures - 1), BACKOFF_CAP_S)
        self.history.append({"t": round(now, 3), "failure": why, "n": self.failures})
        newly = self.failures >= self.attempts and not self.intervention_needed
        if newly:
            self.intervention_needed = True
        return newly

    def verified(self) -> bool:
        """The robot is home (the backend said so); returns True when this cleared
        intervention_needed."""
        cleared = self.intervention_needed
        self.state = HOME
        self.failures = 0
        self.intervention_needed = False
        return cleared

    def due(self, now: float) -> bool:
        """Waiting and the back-off is over: time for the next drive."""
        if self.state == WAIT and now >= self.retry_at:
            self.state = DRIVE
            return True
        return False
