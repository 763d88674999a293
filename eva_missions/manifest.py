"""Skill manifests: what a skill takes, what it writes and how it can fail.

Every skill class carries a ``Manifest``; skills reach the compiler through entry points
(:mod:`eva_missions.registry`), not by being imported. The validator checks missions
against manifests, the compiler builds leaves through ``Manifest.factory``, and
``eva skills`` / ``eva schema`` / docs/skills.md are generated from them.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


class _Required:
    """The default of an argument or mission parameter that has none (one sentinel for
    manifests and missions alike): the mission must give a value."""

    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()

# Argument types and what they accept (checked by ``check_value``).
TYPES = (
    "float",
    "int",
    "bool",
    "str",
    "pose",
    "point",
    "route",
    "target",
    "obstacles",
    "list",
    "dict",
    "any",
    "enum",
)


@dataclass(frozen=True)
class Arg:
    name: str
    type: str
    default: Any = REQUIRED
    doc: str = ""
    unit: str | None = None
    min: float | None = None
    max: float | None = None
    choices: tuple[str, ...] = ()

    @property
    def required(self) -> bool:
        return self.default is REQUIRED


@dataclass(frozen=True)
class Manifest:
    name: str
    doc: str
    args: tuple[Arg, ...] = ()
    outputs: tuple[str, ...] = ()
    failure_reasons: tuple[str, ...] = ()
    factory: Callable[..., Any] | None = field(default=None, compare=False)

    def arg(self, name: str) -> Arg | None:
        return next((a for a in self.args if a.name == name), None)

    def to_record(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "doc": self.doc,
            "args": [
                {
                    "name": a.name,
                    "type": a.type,
                    "required": a.required,
                    "default": None if a.required else a.default,
                    "unit": a.unit,
                    "min": a.min,
                    "max": a.max,
                    "choices": list(a.choices),
                    "doc": a.doc,
                }
                for a in self.args
            ],
            "outputs": list(self.outputs),
            "failure_reasons": list(self.failure_reasons),
        }


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_point(value: Any, sizes: tuple[int, ...] = (2,)) -> bool:
    return (
        isinstance(value, (list, tuple))
        and len(value) in sizes
        and all(_is_number(v) for v in value)
    )


def check_value(arg: Arg, value: Any) -> str | None:
    """Return why ``value`` does not fit ``arg``, or None when it does."""
    kind = arg.type
    if kind == "any":
        return None
    if kind == "float":
        if not _is_number(value):
            return f"'{arg.name}' must be a number, got {_show(value)}"
        return _check_range(arg, float(value))
    if kind == "int":
        if not isinstance(value, int) or isinstance(value, bool):
            return f"'{arg.name}' must be an integer, got {_show(value)}"
        return _check_range(arg, value)
    if kind == "bool":
        return (
            None
            if isinstance(value, bool)
            else f"'{arg.name}' must be true or false, got {_show(value)}"
        )
    if kind in ("str", "enum"):
        if not isinstance(value, str):
            return f"'{arg.name}' must be a string, got {_show(value)}"
        if arg.choices and value not in arg.choices:
            return f"'{arg.name}' must be one of {', '.join(arg.choices)}, got '{value}'"
        return None
    if kind == "pose":
        return (
            None
            if _is_point(value, (2, 3))
            else f"'{arg.name}' must be [x, y] or [x, y, yaw] in metres/radians"
        )
    if kind == "point":
        return None if _is_point(value) else f"'{arg.name}' must be [x, y] in metres"
    if kind == "route":
        ok = isinstance(value, list) and value and all(_is_point(p, (2, 3)) for p in value)
        return (
            None if ok else f"'{arg.name}' must be a non-empty list of [x, y] or [x, y, yaw] points"
        )
    if kind == "target":
        ok = _is_point(value) or (
            isinstance(value, dict) and _is_number(value.get("x")) and _is_number(value.get("y"))
        )
        return (
            None
            if ok
            else f"'{arg.name}' must be a point [x, y] or an obstacle record with x and y"
        )
    if kind in ("obstacles", "list"):
        return None if isinstance(value, list) else f"'{arg.name}' must be a list"
    if kind == "dict":
        return None if isinstance(value, dict) else f"'{arg.name}' must be a mapping"
    return f"'{arg.name}' has unknown type '{kind}'"


def _check_range(arg: Arg, value: float) -> str | None:
    unit = f" {arg.unit}" if arg.unit else ""
    if arg.min is not None and value < arg.min:
        return f"'{arg.name}' must be >= {_shown(arg.min)}{unit}, got {_shown(value)}"
    if arg.max is not None and value > arg.max:
        return f"'{arg.name}' must be <= {_shown(arg.max)}{unit}, got {_shown(value)}"
    return None


def _shown(number: float) -> str:
    """A bound or value as the writer would write it: an integer stays one (100000000,
    not 1e+08); a float is short (0.5, 1e-09)."""
    if isinstance(number, int) and not isinstance(number, bool):
        return str(number)
    return f"{number:g}"


def _show(value: Any) -> str:
    if value is None:  # YAML's empty value ("seconds:" with nothing after it)
        return "nothing (an empty value)"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."
