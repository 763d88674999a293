"""The journal ``DIR/events.jsonl`` and ``eva run --resume DIR``.

Every event is appended and flushed as it happens, so a crash of the executive loses
nothing that had happened (a last line cut short by the crash is ignored). Resuming
reads the journal back: the mission's parameters from its ``mission_start`` and, for
every ``follow_route``, the checkpoints already reached or skipped, so that the route
goes on at the first checkpoint it had not done.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, cast

from eva_missions.context import Event


class JournalError(ValueError):
    """A journal that cannot be resumed; the message names the file."""


def load_journal(path: Path) -> list[Event]:
    if not path.is_file():
        raise JournalError(f"{path}: no journal to resume (events.jsonl is missing)")
    events: list[Event] = []
    lines = path.read_text(encoding="utf-8", errors="replace").splitlines()
    for number, line in enumerate(lines, 1):
        try:
            event = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines):
                break  # cut short by the crash
            raise JournalError(f"{path}:{number}: not a journal line") from None
        if not isinstance(event, dict) or "type" not in event:
            raise JournalError(f"{path}:{number}: not a journal event")
        events.append(cast(Event, event))  # a line MissionContext.record wrote
    if not any(e["type"] == "mission_start" for e in events):
        raise JournalError(f"{path}: the journal has no mission_start")
    return events


def unfinished_mission(path: Path) -> str | None:
    """The mission whose journal ``path`` is, if that run never ended (no ``mission_end``:
    killed, or its machine went down): such a journal is what ``--resume`` needs. None
    for no journal, one that ended, or a file that is no journal."""
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if b'"mission_end"' in data or b'"mission_start"' not in data:
        return None
    try:
        return mission_of(load_journal(path))[0]
    except JournalError:
        return None


def mission_of(events: list[Event]) -> tuple[str, dict[str, Any]]:
    """Name and parameters of the journal's (first) mission."""
    start = next(e for e in events if e["type"] == "mission_start")
    return str(start.get("node")), dict(start.get("detail", {}).get("params", {}))


def route_progress(events: list[Event]) -> dict[str, dict[str, Any]]:
    """``<node>.progress`` blackboard entries of every route the journal shows under way."""
    progress: dict[str, dict[str, Any]] = {}
    points: dict[tuple[str, int], list[float]] = {}
    for event in events:
        node, detail, kind = str(event.get("node")), event.get("detail", {}), event.get("type")
        if kind == "checkpoint_start":
            points[(node, detail["index"])] = detail["point"]
        elif kind in ("checkpoint_reached", "checkpoint_skipped"):
            entry = progress.setdefault(
                node, {"index": 0, "visited": [], "skipped": [], "done": False}
            )
            index = int(detail["index"])
            record = {"index": index, "point": points.get((node, index))}
            if kind == "checkpoint_reached":
                entry["visited"].append(record)
            else:
                entry["skipped"].append({**record, "reason": detail.get("reason")})
            entry["index"] = index + 1
        elif kind == "skill_end" and detail.get("skill") == "follow_route" and node in progress:
            if detail.get("outcome") == "SUCCESS":
                progress[node]["done"] = True
    return {node: entry for node, entry in progress.items() if not entry["done"]}
