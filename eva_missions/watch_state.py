"""The state ``eva watch`` keeps across restarts, in one JSON file written atomically.

What it holds: the watch clock (so a restarted watcher goes on from the same date and
time), the scheduler's record (rounds seen up to when, queued runs, every run so far),
the lockdown, the return-home state (``intervention_needed``), the alerts and which run
was in progress. Each save writes a temporary file beside the target, flushes and fsyncs
it, then renames it over the old one: a SIGKILL at any moment leaves either the old or
the new state, never half of one.
"""

from __future__ import annotations

import json
import os
from datetime import datetime
from pathlib import Path
from typing import Any

VERSION = 1


class StateError(Exception):
    """The state file exists but cannot be used; the message names it."""


def load_state(path: Path) -> dict[str, Any] | None:
    """The saved state, or None when there is none yet."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise StateError(f"{path}: cannot read the watch state ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise StateError(f"{path}: not a watch state (not a text file)") from None
    try:
        state = json.loads(text)
    except json.JSONDecodeError as exc:
        raise StateError(
            f"{path}:{exc.lineno}:{exc.colno}: not a watch state ({exc.msg})"
        ) from None
    if not isinstance(state, dict) or state.get("version") != VERSION:
        raise StateError(f"{path}: not a watch state of version {VERSION}")
    problem = _shape_problem(state)
    if problem:
        raise StateError(f"{path}: not a watch state ({problem})")
    return state


# What a restart reads, and the type each must have.
_SECTIONS: dict[str, type | tuple[type, ...]] = {
    "scheduler": dict,
    "lockdown": (dict, type(None)),
    "homing": dict,
    "alerts": list,
    "alarms": list,
    "runs": list,
    "counter": int,
}


def _shape_problem(state: dict[str, Any]) -> str | None:
    """Why ``state`` cannot be restored, else None (a hand-edited or foreign file)."""
    clock = state.get("clock")
    if not isinstance(clock, dict):
        return "'clock' is missing"
    for key in ("epoch", "now", "anchor"):
        try:
            datetime.fromisoformat(str(clock[key]))
        except (KeyError, ValueError):
            return f"'clock.{key}' is not a date and time"
    for key, kind in _SECTIONS.items():
        if key in state and not isinstance(state[key], kind):
            return f"'{key}' has the wrong type"
    return None


def save_state(path: Path, state: dict[str, Any]) -> None:
    """Write ``state`` atomically (temporary file, fsync, rename, fsync of the folder)."""
    data = json.dumps({**state, "version": VERSION}, indent=1, default=str).encode()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with tmp.open("wb") as handle:
        handle.write(data)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)
    folder = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(folder)
    finally:
        os.close(folder)
