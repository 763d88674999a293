"""The run-time context a compiled mission shares: backend, blackboard, events, report data.

The blackboard is a plain dict of JSON-like values: skills write their outputs and
progress there (``<var>``, ``<node>.reason``), ``$name`` references and expressions read
it. Every event goes to the in-memory list and, when a journal is attached, to
``events.jsonl`` at once, so a crash loses nothing that had happened.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, MutableMapping
from pathlib import Path
from typing import IO, Any, TypedDict

from eva_missions.backend import Backend
from eva_missions.language.budgets import MAX_JOURNAL_BYTES, BudgetExceeded
from eva_missions.operator import OperatorChannel
from eva_missions.protocol import Snapshot

CLOSING_EVENTS = frozenset(
    {
        "mission_end",
        "budget_exceeded",
        "internal_error",
        "halt_error",
        "goal_cancelled",
        "robot_stopped",
        "robot_not_stopped",
        "skill_halted",
        "status",
    }
)
"""Events still recorded once the journal budget is spent: how the run ended."""
RESERVED_NAMES = frozenset(
    {
        "robot",
        "battery",
        "time",
        "comms_age",
        "goto_goals",
        "goto_epoch",
        "capture_requests",
        "frames_saved",
    }
)
"""Blackboard names a mission may read but never write (``set``, a skill's ``output``,
``for_each`` ``as``, parameters; checked when compiling and, for ``output: $ref``, when
the skill starts): the robot's state, the operator-contact age the guards watch, and what
the executive writes from operator commands. ``scope()`` puts the robot's state and
``comms_age`` above anything written, so that an included file cannot silence the
including mission's ``comms_age`` guard."""


class Event(TypedDict):
    """One line of ``events.jsonl`` and of the report's ``events``."""

    t: float  # backend seconds
    type: str
    node: str | None
    detail: dict[str, Any]


LogSink = Callable[[float, str, str, str], None]
"""Where ``log`` lines go as they happen (``eva run``: the terminal): ``(t, level, node,
message)``."""

EventSink = Callable[[str], None]
"""Where each kept event goes as it is recorded, as its journal line (JSON and a newline;
the executive publishes it on ``mission/event``). A sink must never raise or block."""


class ReportSections(TypedDict, total=False):
    """Sections skills add to ``report.json`` (``ctx.report_extra``)."""

    removed_objects: list[dict[str, Any]]  # detect_obstacles: mapped obstacles now gone
    checkpoints: dict[str, list[Any]]  # follow_route: points "visited" and "skipped"
    gas: dict[str, Any]  # gas_survey, ir_scan: the gas map and its source estimate
    frames: list[dict[str, Any]]  # save_frames: every camera frame written
    alarm: dict[str, Any]  # eva watch: the alarm a triggered mission answered


class JournalWriteError(OSError):
    """The journal could not be written: the executive ends the mission (reason
    ``journal_write_failed``); every line written before stays whole in the file."""


class MissionContext:
    def __init__(
        self,
        backend: Backend | None = None,
        report_dir: Path | None = None,
        params: dict[str, Any] | None = None,
    ) -> None:
        self.backend = backend
        self.report_dir = report_dir
        self.params: dict[str, Any] = dict(params or {})
        self.blackboard: MutableMapping[str, Any] = {}
        self.events: list[Event] = []
        self.feedback: dict[str, dict[str, Any]] = {}  # node name -> latest feedback
        self.active_skill: str | None = None
        self.obstacles: dict[str, dict[str, Any]] = {}  # everything found, for the report
        self.report_extra: ReportSections = {}  # sections skills add to report.json
        self.operator: OperatorChannel | None = None  # ask_operator's questions
        self.log_sink: LogSink | None = None
        self.event_sink: EventSink | None = None
        self.backend_lost = False
        self.skills_halted = 0  # skills halted while running (a guard, a higher branch...)
        self.operator_seen: float | None = None  # backend time of the last operator contact
        self._journal: IO[bytes] | None = None
        self._journal_path: Path | None = None
        self._journal_good = 0
        self.journal_failed: JournalWriteError | None = None  # checked after every tick
        self.journal_bytes = 0  # of this run's events (MAX_JOURNAL_BYTES)
        self.journal_spent = False
        self.dropped_events = 0

    # -- time ---------------------------------------------------------------------------
    def now(self) -> float:
        return self.backend.time if self.backend is not None else 0.0

    # -- events ---------------------------------------------------------------------------
    def open_journal(self, path: Path, append: bool = False) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._journal = path.open("ab" if append else "wb")
        self._journal_path = path
        self._journal_good = self._journal.tell()  # bytes of whole lines in the file

    def close_journal(self) -> None:
        if self._journal is not None:
            try:
                self._journal.close()
            except OSError:
                pass  # a write that failed already ended the mission; its line is cut off
            self._journal = None

    def _journal_line(self, line: str) -> None:
        """Append one line; on failure cut the file back to its last whole line, stop
        journaling (events stay in memory for the report) and raise JournalWriteError."""
        assert self._journal is not None
        data = line.encode("utf-8")
        try:
            self._journal.write(data)
            self._journal.flush()
        except OSError as exc:
            journal, self._journal = self._journal, None
            try:
                journal.close()
            except OSError:
                pass
            try:
                if self._journal_path is not None:
                    os.truncate(self._journal_path, self._journal_good)
            except OSError:
                pass
            self.journal_failed = JournalWriteError(
                exc.errno, f"journal {self._journal_path} not written ({exc.strerror or exc})"
            )
            raise self.journal_failed from None
        self._journal_good += len(data)

    def record(self, type_: str, node: str | None = None, **detail: Any) -> Event:
        """Keep an event (journal it, hand it to ``event_sink``). Past MAX_JOURNAL_BYTES
        the first event refused
        raises BudgetExceeded (the executive ends the mission); after that only the
        CLOSING_EVENTS are kept, the rest counted in ``dropped_events``."""
        event: Event = {"t": round(self.now(), 3), "type": type_, "node": node, "detail": detail}
        line = json.dumps(event, default=str) + "\n"
        if self.journal_bytes + len(line) > MAX_JOURNAL_BYTES:
            if not self.journal_spent:
                self.journal_spent = True
                self.dropped_events += 1
                raise BudgetExceeded(
                    f"journal budget spent: more than {MAX_JOURNAL_BYTES} bytes of events "
                    "(budget MAX_JOURNAL_BYTES)"
                )
            if type_ not in CLOSING_EVENTS:
                self.dropped_events += 1
                return event
        self.journal_bytes += len(line)
        self.events.append(event)
        if self.event_sink is not None:
            self.event_sink(line)
        if self._journal is not None:
            self._journal_line(line)
        return event

    # -- scope for $name references and expressions ------------------------------------------
    def scope(self) -> dict[str, Any]:
        snapshot: Snapshot = self.backend.snapshot if self.backend is not None else {}
        robot: dict[str, Any] = {
            "battery": snapshot.get("battery", 1.0),
            "pose": snapshot.get("pose", {}),
            "gas": snapshot.get("gas"),
            "t": snapshot.get("t", 0.0),
        }
        seen = self.operator_seen if self.operator_seen is not None else 0.0
        # The robot's state and comms_age come last: nothing a mission wrote or passed as a
        # parameter can hide them from a guard (the compiler refuses to write them anyway).
        return {
            "goto_goals": [],
            **self.params,
            **self.blackboard,
            "robot": robot,
            "battery": robot["battery"],
            "time": robot["t"],
            "comms_age": robot["t"] - seen,
        }

    def add_obstacles(self, records: list[dict[str, Any]]) -> None:
        for record in records:
            key = str(record.get("id"))
            self.obstacles[key] = {**self.obstacles.get(key, {}), **record}
