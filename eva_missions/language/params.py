"""Mission and subtree parameters: plain values or typed ``{type, default, min, max, ...}``.

A parameter entry is *typed* when it is a mapping with a ``type`` key whose keys are all
in :data:`PARAM_KEYS`; anything else is a plain value (its type is not checked), except a
mapping that is plainly a typed entry with a misspelt key (:func:`miskeyed`), which is an
error: taken as a plain value, its typo would surface far from it, or not at all. Typed
entries are checked like skill arguments (:func:`eva_missions.manifest.check_value`):
the default, ``--param`` overrides and ``with:`` values. A typed entry without a
default is required (a ``use``/``include`` must give it; for a mission, ``--param``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from eva_missions.language.suggest import nearest
from eva_missions.manifest import REQUIRED, TYPES, Arg, check_value

PARAM_KEYS = ("type", "default", "min", "max", "unit", "doc", "choices")
PARAM_TYPES = (*TYPES, "obstacle")
"""``obstacle`` is accepted as a parameter type: an obstacle record (checked as ``target``)."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    arg: Arg | None  # None: a plain value, not type-checked

    @property
    def required(self) -> bool:
        return self.arg is not None and self.arg.required

    @property
    def default(self) -> Any:
        return None if self.arg is None or self.arg.required else self.arg.default

    def check(self, value: Any) -> str | None:
        """Why ``value`` does not fit, or None."""
        if self.arg is None:
            return None
        arg = self.arg
        if arg.type == "obstacle":
            arg = Arg(arg.name, "target", arg.default, arg.doc, arg.unit, arg.min, arg.max)
        return check_value(arg, value)

    def to_record(self) -> dict[str, Any]:
        if self.arg is None:
            return {"name": self.name, "type": "any"}
        a = self.arg
        return {
            "name": self.name,
            "type": a.type,
            "required": a.required,
            "default": self.default,
            "min": a.min,
            "max": a.max,
            "unit": a.unit,
            "doc": a.doc,
            "choices": list(a.choices),
        }


def is_typed(value: Any) -> bool:
    return isinstance(value, dict) and "type" in value and all(k in PARAM_KEYS for k in value)


def miskeyed(name: str, value: Any) -> tuple[list[tuple[str, str]], dict[str, Any]] | None:
    """``(problems, corrected)`` when ``value`` is meant as a typed entry but keys are
    misspelt: it names a parameter type under ``type`` (or under a misspelling of it) and
    has keys outside :data:`PARAM_KEYS`. ``problems`` holds ``(key, problem)`` for each;
    ``corrected`` has each misspelt key replaced by its nearest parameter key where there
    is one, so that the mission's other problems are still found without knock-on errors.
    None for a typed entry and for a plain mapping (one whose ``type``, if any, is not a
    parameter type)."""
    if not isinstance(value, dict) or is_typed(value):
        return None
    keys = [str(k) for k in value]
    type_keys = [k for k in keys if k == "type" or nearest(k, ("type",))]
    if not any(isinstance(value[k], str) and value[k] in PARAM_TYPES for k in type_keys):
        return None
    problems: list[tuple[str, str]] = []
    corrected: dict[str, Any] = {}
    for key in keys:
        known = key if key in PARAM_KEYS else nearest(key, PARAM_KEYS)
        if known is not None:
            corrected.setdefault(known, value[key])
        if key not in PARAM_KEYS:
            hint = f"did you mean '{known}'? " if known else ""
            problems.append(
                (
                    key,
                    f"parameter '{name}': unknown key '{key}'; {hint}"
                    f"a typed parameter takes {', '.join(PARAM_KEYS)}",
                )
            )
    return problems, corrected


def typed_spec(name: str, entry: dict[str, Any]) -> tuple[ParamSpec | None, str | None]:
    """A typed entry -> (spec, None) or (None, problem)."""
    kind = entry.get("type")
    if kind not in PARAM_TYPES:
        return None, f"parameter '{name}': unknown type {kind!r} (types: {', '.join(PARAM_TYPES)})"
    for bound in ("min", "max"):
        value = entry.get(bound)
        if value is not None and (not isinstance(value, (int, float)) or isinstance(value, bool)):
            return None, f"parameter '{name}': '{bound}' must be a number"
    choices = entry.get("choices") or ()
    if not isinstance(choices, list | tuple) or not all(isinstance(c, str) for c in choices):
        return None, f"parameter '{name}': 'choices' must be a list of strings"
    unit = entry.get("unit")
    arg = Arg(
        name,
        str(kind),
        entry.get("default", REQUIRED),
        str(entry.get("doc") or ""),
        None if unit is None else str(unit),
        entry.get("min"),
        entry.get("max"),
        tuple(choices),
    )
    return ParamSpec(name, arg), None
