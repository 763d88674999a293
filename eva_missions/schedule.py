"""Schedules for ``eva watch --schedule``: rounds that recur, their queue and their record.

A schedule file (YAML, loaded by the mission files' bounded loader so every mistake is
reported as ``FILE:LINE:COL``) names a time zone and a list of rounds. Each round is a
mission with parameters and a recurrence: ``every_minutes`` (elapsed time from ``start``)
or ``times`` of day, optionally limited to ``weekdays``. Times of day are computed by
dateutil's ``rrule`` in the schedule's time zone (zoneinfo), so daylight-saving changes
are the library's business; all occurrences are kept in UTC.

:class:`Scheduler` is pure (no clock, no I/O): the watcher gives it the time and the
robot's battery and it says what to run. Its rules:

* an occurrence is *queued* at its time and may start until ``window_minutes`` later;
* a round never has two queued (or a queued and a running) runs: a later occurrence is
  recorded as skipped (``already_queued`` / ``already_running``);
* occurrences whose window passed before the scheduler saw them (the watcher was down)
  follow the round's ``missed`` policy: ``skip`` records each as skipped, ``run_once``
  queues one late run for the newest and records the others as skipped;
* a queued run waits (and says why: ``blackout``, ``battery``, ``lockdown``, ``alarm``,
  ``busy``) while something stands in its way; when its window ends first it is skipped
  with that reason. The highest ``priority`` starts first, then the oldest.

Every occurrence ends up as one record in :attr:`Scheduler.runs`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from datetime import datetime, time, timedelta, timezone
from pathlib import Path
from typing import Any, overload
from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

from dateutil import rrule

from eva_missions.language.errors import Diagnostic, MissionError
from eva_missions.language.yaml_loader import MapNode, Node, ScalarNode, SeqNode, load_yaml

WEEKDAYS = ("mon", "tue", "wed", "thu", "fri", "sat", "sun")
MISSED_POLICIES = ("skip", "run_once")
TOP_KEYS = {"schedule", "timezone", "start", "battery_min", "home_attempts", "rounds", "lockdown"}
ROUND_KEYS = {
    "name",
    "mission",
    "params",
    "every_minutes",
    "times",
    "weekdays",
    "window_minutes",
    "blackouts",
    "priority",
    "missed",
    "battery_min",
}
BLACKOUT_KEYS = {"from", "to", "weekdays"}
LOCKDOWN_KEYS = {"alarm", "level_at_least"}
_HHMM = re.compile(r"^([01]?\d|2[0-3]):([0-5]\d)$")
EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)


@dataclass(frozen=True)
class Blackout:
    """A daily interval of local time (``start`` < ``end``, or across midnight)."""

    start: time
    end: time
    weekdays: tuple[int, ...]  # 0 = Monday; empty: every day

    def covers(self, local: datetime) -> bool:
        t = local.time().replace(tzinfo=None)
        day = local.weekday()
        if self.start <= self.end:
            return self.start <= t < self.end and self._on(day)
        if t >= self.start:  # across midnight: the evening belongs to today's blackout
            return self._on(day)
        return t < self.end and self._on((day - 1) % 7)

    def _on(self, day: int) -> bool:
        return not self.weekdays or day in self.weekdays


@dataclass(frozen=True)
class Round:
    name: str
    mission: Path
    params: dict[str, Any]
    every_minutes: int | None
    times: tuple[time, ...]
    weekdays: tuple[int, ...]
    window: timedelta
    blackouts: tuple[Blackout, ...]
    priority: int
    missed: str
    battery_min: float
    where: str  # FILE:LINE:COL of the round, for messages
    param_where: dict[str, str] = field(default_factory=dict)  # FILE:LINE:COL of each value

    def occurrences(
        self, tz: ZoneInfo, anchor: datetime, after: datetime, until: datetime
    ) -> list[datetime]:
        """Occurrence times in UTC with ``after < t <= until`` (both UTC)."""
        if self.every_minutes is not None:
            return self._every(tz, anchor, after, until)
        local_anchor = anchor.astimezone(tz).replace(tzinfo=None)
        rule = rrule.rrule(
            rrule.DAILY,
            dtstart=local_anchor.replace(hour=0, minute=0, second=0, microsecond=0),
            byweekday=self.weekdays or None,
            byhour=sorted({t.hour for t in self.times}),
            byminute=sorted({t.minute for t in self.times}),
            bysecond=0,
        )
        # the rule runs on naive local wall time; margins cover any UTC offset
        lo = after.astimezone(tz).replace(tzinfo=None) - timedelta(hours=26)
        hi = until.astimezone(tz).replace(tzinfo=None) + timedelta(hours=26)
        wanted = {(t.hour, t.minute) for t in self.times}
        found = []
        for local in rule.between(lo, hi, inc=True):
            if self.every_minutes is None and (local.hour, local.minute) not in wanted:
                continue  # byhour x byminute gives every pair; keep only the asked ones
            utc = local.replace(tzinfo=tz).astimezone(timezone.utc)
            if after < utc <= until:
                found.append(utc)
        return sorted(set(found))

    def _every(
        self, tz: ZoneInfo, anchor: datetime, after: datetime, until: datetime
    ) -> list[datetime]:
        """``every_minutes`` counts elapsed time from ``anchor``, not the wall clock: a
        30-minute round runs every 30 minutes through a daylight-saving change (counted
        on local wall time, the autumn change left a 90-minute gap). ``weekdays`` are
        local days."""
        assert self.every_minutes is not None
        step = timedelta(minutes=self.every_minutes)
        anchor = anchor.astimezone(timezone.utc)
        k = max(0, (after - anchor) // step + 1)  # the first occurrence after 'after'
        found = []
        at = anchor + k * step
        while at <= until:
            if not self.weekdays or at.astimezone(tz).weekday() in self.weekdays:
                found.append(at)
            at += step
        return found

    def in_blackout(self, tz: ZoneInfo, at: datetime) -> bool:
        local = at.astimezone(tz)
        return any(b.covers(local) for b in self.blackouts)


@dataclass(frozen=True)
class LockdownRule:
    """Lock the site down when an alarm closes ``confirmed`` at or above a level."""

    outcome: str
    level_at_least: float


@dataclass(frozen=True)
class Schedule:
    path: Path
    name: str
    tz: ZoneInfo
    start: datetime | None  # UTC anchor of every_minutes rounds (None: the watch clock's start)
    home_attempts: int
    rounds: tuple[Round, ...]
    lockdown_rules: tuple[LockdownRule, ...] = ()

    def round(self, name: str) -> Round | None:
        return next((r for r in self.rounds if r.name == name), None)


# -- loading ------------------------------------------------------------------------------------


class _Errors:
    """Collects diagnostics so one run of the loader reports every mistake."""

    def __init__(self) -> None:
        self.items: list[Diagnostic] = []

    def add(self, node: Node, message: str) -> None:
        self.items.append(node.diagnostic(message))


def load_schedule(path: str | Path) -> Schedule:
    """Read and check a schedule file; raises MissionError (``FILE:LINE:COL: message``)."""
    path = Path(path)
    root = load_yaml(path, "schedule file")
    errors = _Errors()
    if not isinstance(root, MapNode):
        raise root.error("a schedule is a mapping with 'timezone' and 'rounds'")
    _unknown(root, TOP_KEYS, "schedule", errors)
    tz = _timezone(root, errors)
    start = _start(root.get("start"), tz, errors)
    battery_min = _fraction(root.get("battery_min"), 0.3, "battery_min", errors)
    home_attempts = _integer(root.get("home_attempts"), 3, 1, 100, "home_attempts", errors)
    rounds_node = root.get("rounds")
    rounds: list[Round] = []
    if not isinstance(rounds_node, SeqNode) or not len(rounds_node):
        errors.add(rounds_node or root, "'rounds' must be a non-empty list of rounds")
    else:
        for item in rounds_node:
            parsed = _round(item, path, battery_min, errors)
            if parsed is not None:
                if any(r.name == parsed.name for r in rounds):
                    errors.add(item, f"round '{parsed.name}' is defined twice")
                rounds.append(parsed)
    rules = _lockdown_rules(root.get("lockdown"), errors)
    if errors.items:
        raise MissionError(errors.items)
    return Schedule(
        path,
        _text(root.get("schedule"), path.stem),
        tz,
        start,
        home_attempts,
        tuple(rounds),
        rules,
    )


def _unknown(node: MapNode, allowed: set[str], what: str, errors: _Errors) -> None:
    for key in node.keys():
        if key not in allowed:
            known = ", ".join(sorted(allowed))
            errors.add(node.key_node(key) or node, f"{what}: unknown key '{key}' (known: {known})")


def _text(node: Node | None, default: str) -> str:
    if isinstance(node, ScalarNode) and node.value is not None:
        return str(node.text)
    return default


def _timezone(root: MapNode, errors: _Errors) -> ZoneInfo:
    node = root.get("timezone")
    if node is None:
        return ZoneInfo("UTC")
    if not isinstance(node, ScalarNode) or not isinstance(node.value, str):
        errors.add(node, "timezone must be a name such as Europe/Oslo")
        return ZoneInfo("UTC")
    try:
        return ZoneInfo(node.value)
    except (ZoneInfoNotFoundError, ValueError):
        errors.add(node, f"timezone '{node.value}' is not a known time zone")
        return ZoneInfo("UTC")


def _start(node: Node | None, tz: ZoneInfo, errors: _Errors) -> datetime | None:
    if node is None:
        return None
    try:
        return parse_time(str(node.to_python()), tz)
    except ValueError:
        errors.add(node, "start must be a date and time such as '2026-12-14T06:00'")
        return None


def parse_time(text: str, tz: ZoneInfo | timezone = timezone.utc) -> datetime:
    """ISO 8601 date-time; without an offset it is local time in ``tz``. Returns UTC."""
    value = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    if value.tzinfo is None:
        value = value.replace(tzinfo=tz)
    return value.astimezone(timezone.utc)


def _fraction(node: Node | None, default: float, what: str, errors: _Errors) -> float:
    if node is None:
        return default
    value = node.to_python() if isinstance(node, ScalarNode) else None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 <= value <= 1:
        errors.add(node, f"{what} must be a battery level between 0 and 1")
        return default
    return float(value)


def _integer(node: Node | None, default: int, lo: int, hi: int, what: str, errors: _Errors) -> int:
    if node is None:
        return default
    value = node.to_python() if isinstance(node, ScalarNode) else None
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        errors.add(node, f"{what} must be a whole number from {lo} to {hi}")
        return default
    return value


def _clock(node: Node, errors: _Errors) -> time | None:
    # '14:00' unquoted is a YAML 1.1 base-60 integer: the text as written is what counts
    text = node.text if isinstance(node, ScalarNode) else ""
    match = _HHMM.match(str(text).strip())
    if not match:
        errors.add(node, "a time of day is written HH:MM (for example '08:30')")
        return None
    return time(int(match.group(1)), int(match.group(2)))


def _weekdays(node: Node | None, errors: _Errors) -> tuple[int, ...]:
    if node is None:
        return ()
    if not isinstance(node, SeqNode) or not len(node):
        errors.add(node, f"weekdays must be a list of {', '.join(WEEKDAYS)}")
        return ()
    days = []
    for item in node:
        name = str(item.to_python()).lower()[:3] if isinstance(item, ScalarNode) else ""
        if name not in WEEKDAYS:
            errors.add(item, f"unknown weekday (one of {', '.join(WEEKDAYS)})")
        else:
            days.append(WEEKDAYS.index(name))
    return tuple(sorted(set(days)))


def _round(node: Node, schedule_path: Path, battery_min: float, errors: _Errors) -> Round | None:
    if not isinstance(node, MapNode):
        errors.add(node, "a round is a mapping with 'name', 'mission' and a recurrence")
        return None
    _unknown(node, ROUND_KEYS, "round", errors)
    name_node = node.get("name")
    name = name_node.to_python() if isinstance(name_node, ScalarNode) else None
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", name):
        errors.add(name_node or node, "a round needs a 'name' (letters, digits, _ . -)")
        name = "?"
    mission = _mission(node, schedule_path, errors)
    params_node = node.get("params")
    params: dict[str, Any] = {}
    param_where: dict[str, str] = {}
    if params_node is not None:
        if isinstance(params_node, MapNode):
            params = params_node.to_python()
            for key in params:
                value = params_node.get(str(key))
                if value is not None:
                    param_where[str(key)] = f"{value.file}:{value.line}:{value.col}"
        else:
            errors.add(params_node, "params must be a mapping of NAME: VALUE")
    every, times = _recurrence(node, errors)
    blackouts = _blackouts(node.get("blackouts"), errors)
    missed_node = node.get("missed")
    missed = "skip" if missed_node is None else str(missed_node.to_python())
    if missed not in MISSED_POLICIES:
        errors.add(missed_node or node, "missed must be 'skip' or 'run_once'")
    window = _integer(node.get("window_minutes"), 30, 1, 7 * 24 * 60, "window_minutes", errors)
    weekdays = _weekdays(node.get("weekdays"), errors)
    if times and blackouts and _never_starts(times, weekdays, window, blackouts):
        errors.add(
            node,
            f"round '{name}' can never start: each of its times falls in a blackout "
            "for the whole of its launch window",
        )
    return Round(
        name=name,
        mission=mission,
        params=params,
        every_minutes=every,
        times=times,
        weekdays=weekdays,
        window=timedelta(minutes=window),
        blackouts=blackouts,
        priority=_integer(node.get("priority"), 0, -1000, 1000, "priority", errors),
        missed=missed,
        battery_min=_fraction(node.get("battery_min"), battery_min, "battery_min", errors),
        where=f"{node.file}:{node.line}:{node.col}",
        param_where=param_where,
    )


def _mission(node: MapNode, schedule_path: Path, errors: _Errors) -> Path:
    mission_node = node.get("mission")
    if not isinstance(mission_node, ScalarNode) or not isinstance(mission_node.value, str):
        errors.add(mission_node or node, "a round needs 'mission': the path of a mission file")
        return Path("?")
    mission = (schedule_path.parent / mission_node.value).resolve()
    if not mission.is_file():
        errors.add(mission_node, f"mission file '{mission_node.value}' not found")
    return mission


def _recurrence(node: MapNode, errors: _Errors) -> tuple[int | None, tuple[time, ...]]:
    every_node, times_node = node.get("every_minutes"), node.get("times")
    if (every_node is None) == (times_node is None):
        errors.add(node, "a round recurs by exactly one of 'every_minutes' or 'times'")
        return None, ()
    if every_node is not None:
        return _integer(every_node, 60, 1, 7 * 24 * 60, "every_minutes", errors), ()
    if not isinstance(times_node, SeqNode) or not len(times_node):
        errors.add(
            times_node or node, "times must be a list of times of day such as ['08:00', '14:00']"
        )
        return None, ()
    clocks = [_clock(item, errors) for item in times_node]
    return None, tuple(sorted({c for c in clocks if c is not None}))


def _never_starts(
    times: tuple[time, ...], weekdays: tuple[int, ...], window: int, blackouts: tuple[Blackout, ...]
) -> bool:
    """Whether every launch window of a ``times`` round (``window`` minutes from each
    time, on each of its days) lies inside blackouts: a round that would only be skipped."""
    monday = datetime(2026, 12, 14)  # any Monday: a week of local wall-clock times
    for day in weekdays or range(7):
        for at in times:
            start = datetime.combine(monday + timedelta(days=day), at)
            for minute in range(window + 1):
                moment = start + timedelta(minutes=minute)
                if not any(b.covers(moment) for b in blackouts):
                    return False
    return True


def _blackouts(node: Node | None, errors: _Errors) -> tuple[Blackout, ...]:
    if node is None:
        return ()
    if not isinstance(node, SeqNode):
        errors.add(node, "blackouts must be a list of {from: 'HH:MM', to: 'HH:MM'}")
        return ()
    found = []
    for item in node:
        if not isinstance(item, MapNode) or "from" not in item or "to" not in item:
            errors.add(item, "a blackout is {from: 'HH:MM', to: 'HH:MM', weekdays: [...]}")
            continue
        _unknown(item, BLACKOUT_KEYS, "blackout", errors)
        # both are there (checked above)
        start = _clock(item.get("from") or item, errors)
        end = _clock(item.get("to") or item, errors)
        if start is not None and end is not None:
            if start == end:
                errors.add(item, "a blackout's 'from' and 'to' must differ")
            found.append(Blackout(start, end, _weekdays(item.get("weekdays"), errors)))
    return tuple(found)


def _lockdown_rules(node: Node | None, errors: _Errors) -> tuple[LockdownRule, ...]:
    if node is None:
        return ()
    if not isinstance(node, SeqNode):
        errors.add(node, "lockdown must be a list of {alarm: confirmed, level_at_least: N}")
        return ()
    rules = []
    for item in node:
        if not isinstance(item, MapNode):
            errors.add(item, "a lockdown rule is {alarm: confirmed, level_at_least: N}")
            continue
        _unknown(item, LOCKDOWN_KEYS, "lockdown rule", errors)
        alarm = item.get("alarm")
        if alarm is None or alarm.to_python() != "confirmed":
            errors.add(alarm or item, "a lockdown rule's alarm must be 'confirmed'")
        level = item.get("level_at_least")
        value = level.to_python() if isinstance(level, ScalarNode) else None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or value < 0:
            errors.add(level or item, "level_at_least must be a number >= 0")
            continue
        rules.append(LockdownRule("confirmed", float(value)))
    return tuple(rules)


# -- the scheduler ------------------------------------------------------------------------------


@overload
def iso(value: datetime) -> str: ...
@overload
def iso(value: None) -> None: ...
def iso(value: datetime | None) -> str | None:
    return None if value is None else value.astimezone(timezone.utc).isoformat()


@dataclass
class Scheduler:
    """What to run when. State (``checked``, ``runs``) is plain data the watcher persists."""

    schedule: Schedule
    anchor: datetime  # UTC start of every_minutes recurrences without a 'start'
    checked: dict[str, str] = field(default_factory=dict)  # round -> ISO UTC seen up to
    runs: list[dict[str, Any]] = field(default_factory=list)

    def state(self) -> dict[str, Any]:
        return {"checked": dict(self.checked), "runs": self.runs}

    def restore(self, state: dict[str, Any]) -> None:
        self.checked = dict(state.get("checked", {}))
        self.runs = list(state.get("runs", []))

    def pending(self, round_name: str | None = None) -> list[dict[str, Any]]:
        """Queued runs (of one round, or all)."""
        return [
            r
            for r in self.runs
            if r["outcome"] == "queued" and (round_name is None or r["round"] == round_name)
        ]

    def running(self) -> dict[str, Any] | None:
        return next((r for r in self.runs if r["outcome"] == "running"), None)

    def plan(self, now: datetime) -> list[dict[str, Any]]:
        """Take in every occurrence up to ``now``; returns the records made."""
        made = []
        for rnd in self.schedule.rounds:
            seen = self.checked.get(rnd.name)
            after = parse_time(seen) if seen else now - timedelta(microseconds=1)
            anchor = self.schedule.start or self.anchor
            due = rnd.occurrences(self.schedule.tz, anchor, after, now)
            made += self._take(rnd, due, now)
            self.checked[rnd.name] = iso(now)
        return made

    def _take(self, rnd: Round, due: list[datetime], now: datetime) -> list[dict[str, Any]]:
        missed = [t for t in due if t + rnd.window < now]
        current = [t for t in due if t + rnd.window >= now]
        made = []
        late: datetime | None = None
        if rnd.missed == "run_once" and missed and not current:
            late = missed[-1]
        for t in missed:
            if t == late:
                continue
            reason = "missed: its launch window passed while eva watch was not running"
            if late is not None:
                reason += " (run_once: one late run instead)"
            made.append(self._record(rnd, t, now, "skipped", reason))
        for t in [*([late] if late is not None else []), *current]:
            busy = self._busy(rnd.name)
            if busy:
                made.append(self._record(rnd, t, now, "skipped", busy))
                continue
            run = self._record(rnd, t, now, "queued", None)
            if t == late:
                run["window_end"] = iso(now + rnd.window)
                run["late"] = True
            made.append(run)
        return made

    def _busy(self, name: str) -> str | None:
        if self.pending(name):
            return "already_queued: a run of this round is waiting"
        running = self.running()
        if running is not None and running["round"] == name:
            return "already_running: a run of this round is in progress"
        return None

    def _record(
        self, rnd: Round, at: datetime, now: datetime, outcome: str, reason: str | None
    ) -> dict[str, Any]:
        run = {
            "id": len(self.runs) + 1,
            "round": rnd.name,
            "scheduled": iso(at),
            "window_end": iso(at + rnd.window),
            "queued_at": iso(now) if outcome == "queued" else None,
            "start": None,
            "end": None,
            "outcome": outcome,
            "skipped": reason,
            "delayed": [],
            "report": None,
        }
        self.runs.append(run)
        return run

    def next_run(self, now: datetime, blockers: dict[str, str | None]) -> dict[str, Any] | None:
        """The queued run to start now, or None. ``blockers`` maps a round name (or ``*``
        for all) to why it cannot start (None: nothing in the way). Runs whose window has
        ended are skipped with their last delay reason; those that wait say why."""
        ordered = sorted(
            self.pending(),
            key=lambda r: (-self._priority(r["round"]), r["scheduled"]),
        )
        chosen = None
        for run in ordered:
            rnd = self.schedule.round(run["round"])
            if rnd is None:  # the round left the schedule since the state was written
                self._close(run, now, "skipped", "the round is no longer in the schedule")
                continue
            reason = blockers.get("*") or blockers.get(rnd.name)
            if reason is None and rnd.in_blackout(self.schedule.tz, now):
                reason = "blackout"
            if reason is None and chosen is not None:
                reason = "busy: another round starts first"
            if now > parse_time(run["window_end"]):
                why = run["delayed"][-1]["reason"] if run["delayed"] else "window passed"
                self._close(run, now, "skipped", f"launch window ended while delayed: {why}")
                continue
            if reason is None:
                chosen = run
            else:
                self._delay(run, now, reason)
        return chosen

    def _priority(self, name: str) -> int:
        rnd = self.schedule.round(name)
        return rnd.priority if rnd else 0

    @staticmethod
    def _delay(run: dict[str, Any], now: datetime, reason: str) -> None:
        if not run["delayed"] or run["delayed"][-1]["reason"] != reason:
            run["delayed"].append({"at": iso(now), "reason": reason})

    def start(self, run: dict[str, Any], now: datetime) -> None:
        run["outcome"] = "running"
        run["start"] = iso(now)

    def finish(self, run: dict[str, Any], now: datetime, outcome: str) -> None:
        self._close(run, now, outcome, None)

    @staticmethod
    def _close(run: dict[str, Any], now: datetime, outcome: str, reason: str | None) -> None:
        run["outcome"] = outcome
        run["end"] = iso(now)
        if reason is not None:
            run["skipped"] = reason

    def next_due(self, now: datetime, horizon: timedelta) -> datetime | None:
        """The earliest occurrence after ``now`` within ``horizon`` (for idle stepping)."""
        found = []
        for rnd in self.schedule.rounds:
            anchor = self.schedule.start or self.anchor
            found += rnd.occurrences(self.schedule.tz, anchor, now, now + horizon)[:1]
        return min(found) if found else None
