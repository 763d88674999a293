"""JSON Schema (draft 2020-12) of the mission language, generated from the skill manifests.

Point a YAML language server at the output of ``eva schema`` (see the README) to get
completion and checking of mission files in an editor. The schema is a structural
guide: what it cannot express (``$name`` definitions, expressions, state reachability)
``eva validate`` checks.
"""

from __future__ import annotations

from typing import Any

from eva_missions.manifest import Arg, Manifest
from eva_missions.registry import skill_registry

REF = {"type": "string", "pattern": r"^\$[A-Za-z][A-Za-z0-9_]*(\.[A-Za-z0-9_]+)*$"}
NODE = {"$ref": "#/$defs/node"}
_POINT = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
_POSE = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 3}
_TYPE_SCHEMAS: dict[str, dict[str, Any]] = {
    "float": {"type": "number"}, "int": {"type": "integer"}, "bool": {"type": "boolean"},
    "str": {"type": "string"}, "pose": _POSE, "point": _POINT,
    "route": {"type": "array", "items": _POSE, "minItems": 1},
    "target": {"anyOf": [_POINT, {"type": "object", "required": ["x", "y"]}]},
    "obstacles": {"type": "array"}, "list": {"type": "array"}, "dict": {"type": "object"},
    "any": {}, "enum": {"type": "string"},
}


def arg_schema(arg: Arg) -> dict[str, Any]:
    schema = dict(_TYPE_SCHEMAS.get(arg.type, {}))
    if arg.choices:
        schema["enum"] = list(arg.choices)
    if arg.min is not None:
        schema["minimum"] = arg.min
    if arg.max is not None:
        schema["maximum"] = arg.max
    description = arg.doc + (f" [{arg.unit}]" if arg.unit else "")
    return {"anyOf": [schema, REF], "description": description}


def skill_schema(manifest: Manifest) -> dict[str, Any]:
    return {
        "type": ["object", "null"],
        "description": manifest.doc,
        "properties": {a.name: arg_schema(a) for a in manifest.args},
        "required": [a.name for a in manifest.args if a.required],
        "additionalProperties": False,
    }


def _obj(props: dict[str, Any], required: list[str] | None = None) -> dict[str, Any]:
    return {"type": "object", "properties": props, "required": required or [],
            "additionalProperties": False}


def _language_nodes() -> dict[str, dict[str, Any]]:
    children = {"type": "array", "items": NODE, "minItems": 1}
    seconds = {"anyOf": [{"type": "number", "minimum": 0}, REF]}
    decorated = {"anyOf": [NODE, _obj({"do": NODE}, ["do"])]}
    empty = {"type": ["object", "null"], "maxProperties": 0}
    return {
        "sequence": children, "fallback": children,
        "reactive_sequence": children, "reactive_fallback": children,
        "parallel": {"anyOf": [children, _obj({
            "policy": {"anyOf": [{"enum": ["all", "one"]},
                                 _obj({"n": {"type": "integer", "minimum": 1}}, ["n"])]},
            "children": children}, ["children"])]},
        "state_machine": _obj({
            "initial": {"type": "string"},
            "states": {"type": "object", "additionalProperties": _obj(
                {"do": NODE, "on": {"type": "object", "additionalProperties": {"type": "string"}}},
                ["do"])},
        }, ["initial", "states"]),
        "retry": _obj({"times": {"type": "integer", "minimum": 0}, "do": NODE}, ["times", "do"]),
        "repeat": _obj({"times": {"type": "integer", "minimum": -1}, "do": NODE},
                       ["times", "do"]),
        "timeout": _obj({"seconds": seconds, "do": NODE}, ["seconds", "do"]),
        "delay": _obj({"seconds": seconds, "do": NODE}, ["seconds", "do"]),
        "rate": _obj({"period": seconds, "do": NODE}, ["period", "do"]),
        "invert": decorated, "force_success": decorated, "force_failure": decorated,
        "once": {"anyOf": [NODE, _obj({"do": NODE, "until": {"enum": ["completion", "success"]}},
                                      ["do"])]},
        "for_each": _obj({"items": {"anyOf": [REF, {"type": "array"}]},
                          "as": {"type": "string"}, "do": NODE}, ["items", "as", "do"]),
        "succeed": empty, "running": empty,
        "fail": {"anyOf": [{"type": ["string", "null"]}, _obj({"reason": {"type": "string"}})]},
        "wait": {"anyOf": [seconds, _obj({"seconds": seconds}, ["seconds"])]},
        "log": {"anyOf": [{"type": "string"}, _obj({
            "message": {"type": "string"}, "level": {"enum": ["info", "warn", "error"]}},
            ["message"])]},
        "set": {"type": "object", "minProperties": 1},
        "check": {"type": "string", "description": "a condition expression"},
        "use": {"type": "string", "description": "a subtree name"},
        "include": {"anyOf": [{"type": "string"}, _obj(
            {"file": {"type": "string"}, "subtree": {"type": "string"}}, ["file"])]},
    }


def mission_schema() -> dict[str, Any]:
    """The schema: a mission mapping whose nodes are language nodes or registered skills."""
    nodes = {**_language_nodes(),
             **{name: skill_schema(m) for name, m in sorted(skill_registry().items())}}
    modifiers = {
        "name": {"type": "string"},
        "with": {"type": "object"},
        "on_failure": {"anyOf": [{"enum": ["skip", "abort", "ask_operator"]}, _obj({
            "retry": {"type": "integer", "minimum": 0},
            "then": {"enum": ["skip", "abort", "ask_operator"]},
            "question": {"type": "string"}, "timeout": {"type": "number", "minimum": 0},
            "default": {"enum": ["skip", "abort", "retry"]}})]},
    }
    variants = [
        {"type": "object", "properties": {kind: schema, **modifiers}, "required": [kind],
         "additionalProperties": False}
        for kind, schema in nodes.items()
    ]
    param = {"anyOf": [
        _obj({"type": {"type": "string"}, "default": {}, "min": {"type": "number"},
              "max": {"type": "number"}, "unit": {"type": "string"}, "doc": {"type": "string"},
              "choices": {"type": "array", "items": {"type": "string"}}}, ["type"]),
        {}]}
    params = {"type": "object", "additionalProperties": param}
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://eva-missions.example/mission.schema.json",
        "title": "Eva mission",
        "type": "object",
        "required": ["mission", "root"],
        "additionalProperties": False,
        "properties": {
            "mission": {"type": "string", "minLength": 1},
            "description": {"type": "string"},
            "params": params,
            "teleop_override": {"type": "boolean"},
            "guards": {"type": "array", "items": _obj({"when": {"type": "string"}, "do": NODE},
                                                      ["when", "do"])},
            "triggers": {"type": "array", "items": {"type": "object"}},
            "subtrees": {"type": "object", "additionalProperties": _obj(
                {"params": params, "root": NODE, "description": {"type": "string"}}, ["root"])},
            "root": NODE,
        },
        "$defs": {"node": {"oneOf": variants}},
    }
