"""JSON Schema (draft 2020-12) of the mission language, generated from the skill manifests
and the language itself.

Point a YAML language server at the output of ``eva schema`` (see the README) to get
completion and checking of mission files in an editor. The schema follows the compiler:

* every node type the compiler builds and every registered skill, read from the registry
  (:mod:`eva_missions.registry`) when the schema is made, so that installed plugins are
  in it; each with its fields (a plugin's node type, which has no manifest, takes any
  body);
* a closed set of keys wherever the language has one (the mission file, subtrees, node
  bodies, skill arguments, failure policies, guards, states, typed parameters), so that a
  misspelt key is an error;
* ``$name`` / ``$name.field`` references wherever the compiler reads a value: skill
  arguments (also inside a pose, a route, a target...), ``with:`` values, ``set`` values,
  ``for_each`` items, and the fields a parameter may give (``times``, ``seconds``,
  ``period``, ``until``, ``reason``, ``wait``, the fields of an ``on_failure`` mapping);
  a string starting with ``$`` must be a well-formed reference there;
* ``{expr: EXPR}`` computed values in ``set``, expressions in ``check`` and guard
  ``when``, and ``{EXPR}`` templates in ``log`` messages (braces checked as the template
  parser reads them).

What it cannot express ``eva validate`` checks: whether a ``$name`` is a parameter or a
defined variable, the expressions themselves, states and transitions (``initial`` and
``on`` targets name states, reachability), subtree names, included files, ranges of
values given through parameters, and the budgets.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from typing import Any

from eva_missions.context import RESERVED_NAMES
from eva_missions.language.budgets import MAX_NAME_CHARS
from eva_missions.language.compiler import NAME_PATTERN
from eva_missions.language.params import PARAM_KEYS, PARAM_TYPES
from eva_missions.language.values import REF_PATTERN
from eva_missions.manifest import Arg, Manifest
from eva_missions.registry import Registry, default_registry, skill_registry

Schema = dict[str, Any]


def _def(name: str) -> Schema:
    return {"$ref": f"#/$defs/{name}"}


REF = _def("ref")
NODE = _def("node")
VALUE = _def("value")
TEXT = _def("text")

_DOLLAR = r"^\$"
_QUOTED = r"""'(?:[^'\\]|\\[\s\S])*'|"(?:[^"\\]|\\[\s\S])*\""""
_HOLE = rf"""\{{(?!\{{)\s*(?:[^\s}}'"]|{_QUOTED})(?:[^}}'"]|{_QUOTED})*\}}"""
TEMPLATE_PATTERN = rf"^(?:[^{{}}]|\{{\{{|\}}\}}|{_HOLE})*$"
"""A ``log`` template as the template parser reads it: ``{{`` and ``}}`` are literal
braces, a ``{`` opens a non-empty hole closed by the first ``}`` outside a quoted string."""

_THEN = ("skip", "abort", "ask_operator")
_STATE_ENDS = ("done", "abort")


def _or_ref(schema: Schema) -> Schema:
    """``schema``, or a ``$ref`` for a string starting with ``$`` (precise errors both ways)."""
    return {"if": {"type": "string", "pattern": _DOLLAR}, "then": REF, "else": schema}


def _when(condition: Schema, then: Schema, otherwise: Schema) -> Schema:
    """``then`` for what fits ``condition``, else ``otherwise``: a union told apart by
    shape, so that an error is reported against the form that was written."""
    return {"if": condition, "then": then, "else": otherwise}


OBJECT = {"type": "object"}
_WITH_DO = {"type": "object", "required": ["do"]}


def _obj(props: Mapping[str, Any], required: Collection[str] = ()) -> Schema:
    return {
        "type": "object",
        "properties": dict(props),
        "required": list(required),
        "additionalProperties": False,
    }


def _number(
    kind: str = "number", minimum: float | None = None, maximum: float | None = None
) -> Schema:
    schema: Schema = {"type": kind}
    if minimum is not None:
        schema["minimum"] = minimum
    if maximum is not None:
        schema["maximum"] = maximum
    return schema


# --------------------------------------------------------------------------- values


def _point(sizes: tuple[int, int], refs: bool) -> Schema:
    item = _or_ref({"type": "number"}) if refs else {"type": "number"}
    return {"type": "array", "items": item, "minItems": sizes[0], "maxItems": sizes[1]}


def _typed(kind: str, refs: bool) -> Schema:
    """What an argument (or parameter default) of type ``kind`` accepts
    (``manifest.check_value``); with ``refs``, ``$refs`` inside it too."""
    point, pose = _point((2, 2), refs), _point((2, 3), refs)
    coordinate = _or_ref({"type": "number"}) if refs else {"type": "number"}
    anything = VALUE if refs else {}
    schemas: dict[str, Schema] = {
        "float": {"type": "number"},
        "int": {"type": "integer"},
        "bool": {"type": "boolean"},
        "str": TEXT if refs else {"type": "string"},
        "enum": TEXT if refs else {"type": "string"},
        "pose": pose,
        "point": point,
        "route": {"type": "array", "items": _or_ref(pose) if refs else pose, "minItems": 1},
        "target": _when(
            OBJECT,
            {
                "required": ["x", "y"],
                "properties": {"x": coordinate, "y": coordinate},
                "additionalProperties": anything,
            },
            point,
        ),
        "obstacles": {"type": "array", "items": anything},
        "list": {"type": "array", "items": anything},
        "dict": {"type": "object", "additionalProperties": anything},
        "any": anything,
    }
    if kind == "obstacle":  # a parameter type: checked as a target
        return schemas["target"]
    return dict(schemas.get(kind, anything))


def arg_schema(arg: Arg) -> Schema:
    """A skill argument: its type (with ``$refs`` inside) or a ``$ref``."""
    schema = _typed(arg.type, refs=True)
    if arg.choices:
        schema = {"enum": list(arg.choices)}
    if arg.type in ("float", "int"):
        schema.update(_number(schema["type"], arg.min, arg.max))
    if arg.name == "output":  # the compiler writes it: not a reserved name
        schema = {"allOf": [schema, {"not": {"enum": sorted(RESERVED_NAMES)}}]}
    description = arg.doc + (f" [{arg.unit}]" if arg.unit else "")
    if not arg.required:
        description += f" (default: {arg.default!r})"
    return {**_or_ref(schema), "description": description}


def skill_schema(manifest: Manifest) -> Schema:
    """A skill's arguments (no body stands for ``{}``: only when none is required)."""
    required = [a.name for a in manifest.args if a.required]
    return {
        "type": "object" if required else ["object", "null"],
        "description": manifest.doc,
        "properties": {a.name: arg_schema(a) for a in manifest.args},
        "required": required,
        "additionalProperties": False,
    }


# --------------------------------------------------------------------------- language nodes


def _literal(schema: Schema, what: str) -> Schema:
    """A field read when compiling: a literal, or a ``$parameter`` substituted then."""
    return {**_or_ref(schema), "description": f"{what} (a literal or a $parameter)"}


def _language_nodes() -> dict[str, Schema]:
    """The body of each of the language's own node types (``eva_missions.language.builders``)."""
    children = {
        "type": "array",
        "items": NODE,
        "minItems": 1,
        "description": "the child nodes (at least one)",
    }
    do = {**NODE, "description": "the child node"}
    decorated = _when(_WITH_DO, _obj({"do": do}, ["do"]), NODE)
    seconds = _literal(_number(minimum=0, maximum=1e7), "sim seconds")
    empty = {
        "type": ["object", "null"],
        "maxProperties": 0,
        "description": "takes no arguments: write {}",
    }

    def field(key: str, schema: Schema) -> Schema:
        return _obj({key: schema, "do": do}, [key, "do"])

    return {
        "sequence": {**children, "description": "children in order (remembers the running child)"},
        "fallback": {**children, "description": "the first child that succeeds"},
        "reactive_sequence": {**children, "description": "a sequence re-checked every tick"},
        "reactive_fallback": {**children, "description": "a fallback re-checked every tick"},
        "parallel": {
            **_when(
                {"type": "array"},
                children,
                _obj(
                    {
                        "policy": _when(
                            OBJECT,
                            {
                                **_obj(
                                    {
                                        "n": _number("integer", 1),
                                        "failures": _number("integer", 1),
                                    }
                                ),
                                "minProperties": 1,
                            },
                            {"enum": ["all", "one"]},
                        ),
                        "children": children,
                    },
                    ["children"],
                ),
            ),
            "description": "tick all children; succeed when N succeeded",
        },
        "state_machine": {
            **_obj(
                {
                    "initial": {**_def("name"), "description": "the first state"},
                    "states": {
                        "type": "object",
                        "minProperties": 1,
                        "propertyNames": {**_def("name"), "not": {"enum": list(_STATE_ENDS)}},
                        "additionalProperties": _obj(
                            {
                                "do": do,
                                "on": {
                                    "type": "object",
                                    "additionalProperties": _def("name"),
                                    "description": "outcome: next state, done or abort",
                                },
                            },
                            ["do"],
                        ),
                    },
                },
                ["initial", "states"],
            ),
            "description": "states with transitions on outcomes",
        },
        "retry": {
            **field("times", _literal(_number("integer", 0, 1_000_000), "more attempts")),
            "description": "N more attempts after a failure",
        },
        "repeat": {
            **field(
                "times",
                _literal(
                    {**_number("integer", -1, 1_000_000), "not": {"const": 0}},
                    "successes needed, -1: forever",
                ),
            ),
            "description": "N successes in a row",
        },
        "timeout": {**field("seconds", seconds), "description": "fail if still running after S"},
        "delay": {**field("seconds", seconds), "description": "start the child after S"},
        "rate": {
            **field("period", _literal(_number(minimum=0.001, maximum=1e7), "sim seconds")),
            "description": "tick the child at most every S sim seconds",
        },
        "invert": {**decorated, "description": "success <-> failure"},
        "force_success": {**decorated, "description": "failure -> success"},
        "force_failure": {**decorated, "description": "success -> failure"},
        "once": {
            **_when(
                _WITH_DO,
                _obj(
                    {
                        "do": do,
                        "until": _literal(
                            {"enum": ["completion", "success"]}, "completion | success"
                        ),
                    },
                    ["do"],
                ),
                NODE,
            ),
            "description": "run the child to completion once",
        },
        "for_each": {
            **_obj(
                {
                    "items": {
                        **_or_ref({"type": "array", "items": VALUE}),
                        "description": "a list or a $variable",
                    },
                    "as": {**_def("variable"), "description": "the loop variable's name"},
                    "do": do,
                },
                ["items", "as", "do"],
            ),
            "description": "run do per item",
        },
        "succeed": {**empty, "description": "succeeds"},
        "running": {**empty, "description": "stays running"},
        "fail": {
            **_when(
                OBJECT,
                _obj({"reason": _literal(TEXT, "why")}),
                {"type": ["string", "number", "boolean", "null"]},
            ),
            "description": "fails with that reason",
        },
        "wait": {
            **_when(OBJECT, _obj({"seconds": seconds}, ["seconds"]), seconds),
            "description": "wait S sim seconds",
        },
        "log": {
            **_when(
                OBJECT,
                _obj(
                    {"message": _def("template"), "level": {"enum": ["info", "warn", "error"]}},
                    ["message"],
                ),
                _def("template"),
            ),
            "description": "record a log event: text with {expression} holes",
        },
        "set": {
            "type": "object",
            "minProperties": 1,
            "propertyNames": _def("variable"),
            "additionalProperties": _def("set_value"),
            "description": "write blackboard variables ({expr: EXPR} computes)",
        },
        "check": {**_def("expression"), "description": "success when the expression is true"},
        "use": {**_def("name"), "description": "a subtree of this file (with: its parameters)"},
        "include": {
            **_when(
                OBJECT,
                _obj(
                    {"file": {"type": "string", "minLength": 1}, "subtree": _def("name")}, ["file"]
                ),
                {"type": "string", "minLength": 1},
            ),
            "description": "another file's root or subtree (with: its parameters)",
        },
    }


LANGUAGE_NODES = tuple(_language_nodes())
"""The node types this module has a schema for (a test keeps them the compiler's)."""


def registered(registry: Registry | None = None) -> tuple[dict[str, Manifest], list[str]]:
    """The skills and the node types (sorted) of ``registry``; by default the registered
    ones (``skill_registry()``, ``default_registry()``), installed plugins included."""
    if registry is not None:
        return registry.skills, sorted(registry.nodes)
    return skill_registry(), sorted(default_registry().nodes)


# --------------------------------------------------------------------------- definitions


def _param() -> Schema:
    """A parameter entry: typed when it is a mapping with ``type`` and only the keys
    ``PARAM_KEYS`` (``params.is_typed``); anything else is a plain value."""
    typed = {
        **_obj(
            {
                "type": {"enum": list(PARAM_TYPES)},
                "default": {"description": "the value when none is given (none: required)"},
                "min": {"type": ["number", "null"]},
                "max": {"type": ["number", "null"]},
                "unit": {},
                "doc": {},
                "choices": {"type": ["array", "null"], "items": {"type": "string"}},
            },
            ["type"],
        ),
        "allOf": [
            {
                "if": {"properties": {"type": {"const": kind}}},
                "then": {"properties": {"default": _typed(kind, refs=False)}},
            }
            for kind in PARAM_TYPES
        ],
    }
    return {
        "if": {"type": "object", "required": ["type"], "propertyNames": {"enum": list(PARAM_KEYS)}},
        "then": typed,
        "description": "a plain value, or {type, default, min, max, unit, doc, choices}",
    }


def _on_failure() -> Schema:
    return {
        "description": "what to do when the node fails",
        **_when(
            OBJECT,
            _obj(
                {
                    "retry": _literal(_number("integer", 0, 1000), "retries before 'then'"),
                    "then": _literal({"enum": list(_THEN)}, "skip | abort | ask_operator"),
                    "question": _literal(TEXT, "ask_operator: the question"),
                    "timeout": _literal(
                        {"type": ["number", "null"], "minimum": 0, "maximum": 1e7},
                        "ask_operator: take 'default' after this many sim seconds",
                    ),
                    "default": _literal(
                        {"enum": ["skip", "abort", "retry"]}, "ask_operator: the answer on timeout"
                    ),
                }
            ),
            {"enum": list(_THEN)},
        ),
    }


def _node(nodes: Mapping[str, Schema]) -> Schema:
    """A node: exactly one type key, plus the modifiers (``with`` only for use/include)."""
    modifiers: dict[str, Schema] = {
        "name": {**_def("name"), "description": "a readable name for the node"},
        "on_failure": _on_failure(),
        "with": {
            "type": "object",
            "propertyNames": _def("name"),
            "additionalProperties": VALUE,
            "description": "use / include: parameter values",
        },
        "outputs": {
            "type": "object",
            "propertyNames": _def("name"),
            "additionalProperties": _def("variable"),
            "description": "use / include: the subtree's outputs -> the caller's variables",
        },
    }
    return {
        "type": "object",
        "properties": {**nodes, **modifiers},
        "additionalProperties": False,
        "oneOf": [{"required": [kind]} for kind in nodes],
        # ``with`` and ``outputs`` go only with use / include (the error then points at
        # the key)
        "if": {"not": {"anyOf": [{"required": ["use"]}, {"required": ["include"]}]}},
        "then": {
            "properties": {
                "with": {"not": {}, "description": "only with use / include"},
                "outputs": {"not": {}, "description": "only with use / include"},
            }
        },
    }


def mission_schema(registry: Registry | None = None) -> Schema:
    """The schema: a mission mapping whose nodes are the node types and skills of
    ``registry`` (default: those registered, as the compiler's)."""
    skills, kinds = registered(registry)
    language = _language_nodes()
    nodes = {
        kind: language.get(kind, {"description": "a node type without a schema"}) for kind in kinds
    }
    nodes.update({name: skill_schema(m) for name, m in sorted(skills.items())})
    name = {"type": "string", "pattern": NAME_PATTERN.pattern}
    params = {
        "type": "object",
        "propertyNames": _def("variable"),
        "additionalProperties": _def("param"),
    }
    header: dict[str, Schema] = {
        "mission": {
            "type": "string",
            "minLength": 1,
            "maxLength": MAX_NAME_CHARS,
            "description": "the mission's name",
        },
        "description": {"type": "string"},
        "params": {**params, "description": "overridable with --param NAME=VALUE"},
        "teleop_override": {
            "type": "boolean",
            "description": "operator takeover pauses the mission",
        },
        "guards": {
            "type": "array",
            "description": "checked every tick, first = highest",
            "items": _obj({"when": _def("expression"), "do": NODE}, ["when", "do"]),
        },
        "triggers": {
            "type": "array",
            "items": {"type": "object"},
            "description": "kept for the alarm watcher",
        },
        "subtrees": {
            "type": "object",
            "propertyNames": _def("name"),
            "additionalProperties": _obj(
                {
                    "params": params,
                    "root": NODE,
                    "description": {"type": "string"},
                    "outputs": {
                        "type": "array",
                        "items": _def("variable"),
                        "uniqueItems": True,
                        "description": "variables written back to the caller",
                    },
                },
                ["root"],
            ),
        },
        "root": {**NODE, "description": "the mission's top node"},
    }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": "https://eva-missions.example/mission.schema.json",
        "title": "Eva mission",
        "description": "A mission file (a library: subtrees and no root).",
        "type": "object",
        "required": ["mission"],
        "anyOf": [{"required": ["root"]}, {"required": ["subtrees"]}],
        "additionalProperties": False,
        "properties": header,
        "$defs": {
            "node": _node(nodes),
            "ref": {
                "type": "string",
                "pattern": REF_PATTERN.pattern,
                "description": "$name or $name.field: a parameter or a variable",
            },
            "text": {
                "type": "string",
                "if": {"pattern": _DOLLAR},
                "then": REF,
                "description": "text; starting with $ it is a reference",
            },
            "value": {
                "description": "data; a string starting with $ is a reference",
                "if": {"type": "string"},
                "then": TEXT,
                "items": VALUE,
                "additionalProperties": VALUE,
            },
            "set_value": {
                "description": "a value ($refs resolved) or {expr: EXPR}",
                "if": {"type": "object", "required": ["expr"], "maxProperties": 1},
                "then": {"properties": {"expr": _def("expression")}},
                "else": VALUE,
            },
            "name": {**name, "description": "an identifier"},
            "variable": {
                **name,
                "not": {"enum": sorted(RESERVED_NAMES)},
                "description": "an identifier that is not a reserved name",
            },
            "param": _param(),
            "expression": {
                "type": ["string", "number", "boolean"],
                "description": "an expression (names without $)",
            },
            "template": {
                **_when(
                    {"type": "string"},
                    {"pattern": TEMPLATE_PATTERN},
                    {"type": ["number", "boolean"]},
                ),
                "description": "text with {expression} holes; {{ }} for braces",
            },
        },
    }
