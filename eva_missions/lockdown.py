"""Lockdown: stop, go home, stay there until released.

A lockdown comes from an operator (``eva lockdown``, over the watcher's control plane),
from the platform (a message on :data:`SITE_LOCKDOWN`, ``{"lockdown": true|false,
"robots": ["eva"] | "*", "by": ..., "reason": ...}``) or from a schedule rule on alarms
(a confirmed gas alarm at or above a level). While it holds, the watcher stops the
current mission, sends the robot home, and starts no round and no alarm response; a
release lets them go on. The lockdown is part of the watch state, so a restart keeps it.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from eva_missions.protocol import SITE

if TYPE_CHECKING:
    from eva_missions.schedule import LockdownRule

SITE_LOCKDOWN = f"{SITE}/lockdown"


@dataclass
class Lockdown:
    active: bool = False
    source: str | None = None  # operator, platform, rule
    by: str | None = None
    reason: str | None = None
    since: str | None = None  # watch clock, ISO UTC
    since_t: float | None = None  # backend seconds

    def to_record(self) -> dict[str, Any]:
        return dict(self.__dict__)

    @classmethod
    def from_record(cls, record: dict[str, Any] | None) -> Lockdown:
        known = set(cls.__dataclass_fields__)
        return cls(**{k: v for k, v in (record or {}).items() if k in known})

    def order(self, source: str, by: str, reason: str, at: str, t: float) -> bool:
        """Lock down; returns False when it already was (the first order stands)."""
        if self.active:
            return False
        self.active, self.source, self.by, self.reason = True, source, by, reason
        self.since, self.since_t = at, t
        return True

    def release(self) -> bool:
        """Release; returns False when there was no lockdown."""
        if not self.active:
            return False
        self.active = False
        return True


def site_message_applies(message: dict[str, Any], robot: str) -> bool:
    """A platform message names this robot (``robots`` a list of names, or ``*``)."""
    robots = message.get("robots", "*")
    return robots == "*" or (isinstance(robots, list) and robot in robots)


def rule_fires(
    rules: Iterable[LockdownRule], outcome: str | None, level: float | None
) -> LockdownRule | None:
    """The first lockdown rule an alarm's closing meets, or None."""
    for rule in rules:
        if outcome == rule.outcome and level is not None and level >= rule.level_at_least:
            return rule
    return None
