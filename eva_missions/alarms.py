"""Alarms from the platform's mounted gas detectors: triggers, debounce, queue.

A mission's ``triggers`` section declares what starts it::

    triggers:
      - gas_alarm: {detectors: ["*"], threshold: 20.0, hold_s: 2.0}

A detector raises an alarm when its level stays above ``threshold`` for ``hold_s``
seconds of backend time (every sample in that window above it), or, with ``k`` and
``n``, when ``k`` of its last ``n`` samples are above it. Noise around a mean just
below the threshold therefore raises nothing (the original system alarmed on one
sample). While a detector's alarm is queued or handled, more alarms from it are
dropped; the queue serves the highest level first.
"""

from __future__ import annotations

import fnmatch
import heapq
import itertools
import math
import queue
from collections import deque
from dataclasses import dataclass, field
from typing import Any

TRIGGER_KEYS = {"detectors", "threshold", "hold_s", "k", "n", "priority"}
# 5 s: six 1 Hz samples in a row. The original's case (mean 17.1, noise 0.5, threshold
# 17.7) has a sample above the threshold 11.5 % of the time, six in a row about once in
# 5 days of samples; with 2 s (three in a row) it would alarm every 10 minutes or so.
DEFAULT_HOLD_S = 5.0
SILENT_AFTER_S = 5.0  # a detector that says nothing for this long raises detector_silent


class TriggerError(ValueError):
    """A trigger that cannot be used; the message names the field, and ``field`` is it
    (None: the trigger as a whole), so that a mission file's check can point at it."""

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


@dataclass(frozen=True)
class GasAlarmTrigger:
    detectors: tuple[str, ...] = ("*",)
    threshold: float = 20.0
    hold_s: float = DEFAULT_HOLD_S
    k: int | None = None
    n: int | None = None

    def matches(self, detector: str) -> bool:
        return any(fnmatch.fnmatchcase(detector, pattern) for pattern in self.detectors)

    @classmethod
    def from_spec(cls, spec: Any) -> GasAlarmTrigger:
        if not isinstance(spec, dict):
            raise TriggerError("gas_alarm must be a mapping")
        unknown = sorted(set(spec) - TRIGGER_KEYS)
        if unknown:
            known = ", ".join(sorted(TRIGGER_KEYS))
            raise TriggerError(
                f"gas_alarm has no field '{unknown[0]}' (fields: {known})", unknown[0]
            )
        detectors = spec.get("detectors", ["*"])
        if not isinstance(detectors, list) or not all(isinstance(d, str) and d for d in detectors):
            raise TriggerError(
                "gas_alarm.detectors must be a list of detector ids or patterns", "detectors"
            )
        threshold = _number(spec.get("threshold", 20.0), "threshold", 0.0)
        hold_s = _number(spec.get("hold_s", DEFAULT_HOLD_S), "hold_s", 0.0)
        k, n = spec.get("k"), spec.get("n")
        if (k is None) != (n is None):
            given = "k" if k is not None else "n"
            raise TriggerError("gas_alarm needs both k and n, or neither", given)
        if k is not None and not (isinstance(k, int) and isinstance(n, int) and 1 <= k <= n <= 100):
            raise TriggerError("gas_alarm k and n must be integers with 1 <= k <= n <= 100", "k")
        return cls(tuple(detectors), threshold, hold_s, k, n)


def triggers_of(mission_triggers: list[dict[str, Any]]) -> list[GasAlarmTrigger]:
    """The gas-alarm triggers of a mission's ``triggers`` list."""
    return [trigger_of(entry) for entry in mission_triggers]


def trigger_of(entry: Any) -> GasAlarmTrigger:
    """One entry of a ``triggers`` list; TriggerError (naming the field) if it is bad."""
    if not isinstance(entry, dict) or len(entry) != 1:
        raise TriggerError("each trigger must be a mapping with one key, e.g. gas_alarm")
    kind, spec = next(iter(entry.items()))
    if kind != "gas_alarm":
        raise TriggerError(f"unknown trigger '{kind}' (known: gas_alarm)")
    return GasAlarmTrigger.from_spec(spec)


def _number(value: Any, name: str, minimum: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TriggerError(f"gas_alarm.{name} must be a number", name)
    if value < minimum:
        raise TriggerError(f"gas_alarm.{name} must be >= {minimum:g}", name)
    return float(value)


@dataclass
class Alarm:
    detector: str
    position: list[float]
    level: float
    raised_at: float
    trigger: int  # index of the mission/trigger pair that fired
    record: dict[str, Any] = field(default_factory=dict)

    def open_record(self, mission: str, **assignment: Any) -> dict[str, Any]:
        """Start this alarm's record (``record``, also returned): what raised it, then
        ``assignment`` (a fleet's robot and choice), then the outcome fields, filled in
        as the response runs, and the mission that answers it."""
        self.record = {
            "detector": self.detector,
            "position": self.position,
            "raised_at": self.raised_at,
            "level": round(self.level, 3),
            **assignment,
            "outcome": None,
            "measured_level": None,
            "response_time_s": None,
            "report": None,
            "mission": mission,
        }
        return self.record

    def params(self) -> dict[str, Any]:
        """What the triggered mission sees as its ``alarm`` parameter."""
        return {
            "detector": self.detector,
            "position": self.position,
            "level": self.level,
            "raised_at": self.raised_at,
        }


class Debouncer:
    """One detector under one trigger: fires once per excursion above the threshold."""

    def __init__(self, trigger: GasAlarmTrigger) -> None:
        self.trigger = trigger
        self.above_since: float | None = None
        self.window: deque[bool] = deque(maxlen=trigger.n or 1)
        self.armed = True  # re-armed when the level falls back below the threshold

    def sample(self, t: float, level: float) -> bool:
        trig = self.trigger
        above = level > trig.threshold
        if not above:
            self.above_since = None
            self.armed = True
        elif self.above_since is None:
            self.above_since = t
        self.window.append(above)
        if not self.armed:
            return False
        if trig.k is not None:
            fired = len(self.window) == trig.n and sum(self.window) >= trig.k
        else:
            fired = self.above_since is not None and t - self.above_since >= trig.hold_s - 1e-9
        if fired:
            self.armed = False
        return fired


class AlarmQueue:
    """Pending alarms by priority (highest level first), one per detector at a time."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, Alarm]] = []
        self._order = itertools.count()
        self.busy: set[str] = set()  # detectors queued or being handled

    def push(self, alarm: Alarm) -> bool:
        if alarm.detector in self.busy:
            return False
        self.busy.add(alarm.detector)
        heapq.heappush(self._heap, (-alarm.level, next(self._order), alarm))
        return True

    def pop(self) -> Alarm | None:
        return heapq.heappop(self._heap)[2] if self._heap else None

    def requeue(self, alarm: Alarm, urgent: bool = False) -> None:
        """Put back an alarm taken with ``pop`` (its detector stays busy): one no robot
        could take yet, or one whose robot was lost or taken (``urgent``: first among
        alarms of its level)."""
        order = -1 - next(self._order) if urgent else next(self._order)
        heapq.heappush(self._heap, (-alarm.level, order, alarm))

    def oldest(self) -> float | None:
        """When the longest-waiting alarm was raised (None when empty)."""
        return min(alarm.raised_at for _, _, alarm in self._heap) if self._heap else None

    def done(self, alarm: Alarm) -> None:
        self.busy.discard(alarm.detector)

    def __len__(self) -> int:
        return len(self._heap)


class DetectorWatch:
    """Feeds detector samples to the debouncers and notices silent detectors."""

    def __init__(self, triggers: list[GasAlarmTrigger]) -> None:
        self.triggers = triggers
        self._debouncers: dict[tuple[str, int], Debouncer] = {}
        self.last_seen: dict[str, float] = {}
        self.last_level: dict[str, float] = {}
        self.positions: dict[str, list[float]] = {}
        self.silent: set[str] = set()

    def sample(self, detector: str, position: list[float], t: float, level: float) -> list[Alarm]:
        self.last_seen[detector] = t
        self.last_level[detector] = level
        self.positions[detector] = position
        alarms = []
        for index, trigger in enumerate(self.triggers):
            if not trigger.matches(detector):
                continue
            debouncer = self._debouncers.setdefault((detector, index), Debouncer(trigger))
            if debouncer.sample(t, level):
                alarms.append(Alarm(detector, position, level, t, index))
        return alarms

    def newly_silent(self, now: float) -> list[str]:
        """Detectors heard before that have said nothing for SILENT_AFTER_S."""
        found = []
        for detector, seen in self.last_seen.items():
            quiet = now - seen > SILENT_AFTER_S
            if quiet and detector not in self.silent:
                self.silent.add(detector)
                found.append(detector)
            elif not quiet:
                self.silent.discard(detector)
        return found


class DetectorFeed:
    """The platform's detector samples as a watcher reads them.

    The zenoh callback only enqueues (``put``); the watcher's loop calls ``read(now)``
    once a tick, which feeds every queued sample to each trigger's debouncers and
    returns the alarms raised (``trigger`` set to the index of the watch that fired) and
    the detectors that fell silent.
    """

    def __init__(self, watches: list[DetectorWatch]) -> None:
        self.watches = watches
        self._samples: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()

    def put(self, sample: dict[str, Any]) -> None:
        self._samples.put(sample)

    def read(self, now: float) -> tuple[list[Alarm], list[str]]:
        raised: list[Alarm] = []
        while True:
            try:
                sample = self._samples.get_nowait()
            except queue.Empty:
                break
            level = sample.get("level")
            if level is None:
                continue
            detector, position = str(sample.get("id")), list(sample.get("position", [0, 0]))
            for index, watch in enumerate(self.watches):
                for alarm in watch.sample(detector, position, float(sample["t"]), float(level)):
                    alarm.trigger = index
                    raised.append(alarm)
        silent = [d for watch in self.watches for d in watch.newly_silent(now)]
        return raised, silent
