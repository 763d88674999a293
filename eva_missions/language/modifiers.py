"""Modifiers the compiler applies around nodes: ``on_failure`` policies and ``guards``.

They are not node types (no entry point names them): ``on_failure`` wraps any node,
``guards`` wrap a mission's root. The compiler calls them directly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import py_trees

from eva_missions.language.fields import literal_fields
from eva_missions.language.yaml_loader import MapNode, Node, ScalarNode, SeqNode
from eva_missions.manifest import Arg, check_value
from eva_missions.nodes.guards import Guard
from eva_missions.nodes.policy import OnFailure

if TYPE_CHECKING:
    from eva_missions.language.compiler import Compiler

Behaviour = py_trees.behaviour.Behaviour

_THEN = ("skip", "abort", "ask_operator")
_POLICY_ARGS = (
    Arg("retry", "int", 0, "retries before 'then'", None, 0, 1000),
    Arg("then", "enum", "abort", "skip | abort | ask_operator", choices=_THEN),
    Arg("question", "str", "", "ask_operator: the question"),
    Arg("timeout", "float", None, "ask_operator: take 'default' after this long", "s", 0.0, 1e7),
    Arg(
        "default",
        "enum",
        "abort",
        "ask_operator: answer on timeout",
        choices=("skip", "abort", "retry"),
    ),
)


def wrap_policy(compiler: Compiler, node: Node, child: Behaviour | None) -> Behaviour | None:
    """``on_failure: skip`` or ``on_failure: {retry, then, question, timeout, default}``."""
    if isinstance(node, ScalarNode):
        if node.value not in _THEN:
            compiler.error(
                node,
                f"on_failure must be one of {', '.join(_THEN)} or a mapping "
                "{retry, then, question, timeout, default}",
            )
            return None
        values: dict[str, Any] | None = {a.name: a.default for a in _POLICY_ARGS}
        assert values is not None
        values["then"] = node.value
    else:
        spec = tuple(
            a if a.name != "timeout" else Arg("timeout", "any", None) for a in _POLICY_ARGS
        )
        values, _ = literal_fields(compiler, node, "on_failure", spec, None)
        if values is not None and values["timeout"] is not None:
            problem = check_value(_POLICY_ARGS[3], values["timeout"])
            if problem:
                compiler.error(node, f"'on_failure': {problem}")
                return None
    if values is None or child is None:
        return None
    timeout = None if values["timeout"] is None else float(values["timeout"])
    return OnFailure(
        f"on_failure({child.name})",
        child,
        int(values["retry"]),
        values["then"],
        values["question"],
        timeout,
        values["default"],
    )


def build_guards(compiler: Compiler, node: Node | None) -> tuple[list[Guard], list[dict[str, Any]]]:
    """``guards: [{when: EXPR, do: NODE}, ...]`` -> guards (highest priority first)."""
    if node is None:
        return [], []
    if not isinstance(node, SeqNode):
        compiler.error(node, "'guards' must be a list of {when: EXPR, do: NODE}")
        return [], []
    guards: list[Guard] = []
    records: list[dict[str, Any]] = []
    for item in node:
        if not isinstance(item, MapNode):
            compiler.error(item, "a guard must be a mapping {when: EXPR, do: NODE}")
            continue
        compiler._check_keys(item, ("when", "do"), "guard")
        when, do = item.get("when"), item.get("do")
        if when is None or do is None:
            compiler.error(item, "a guard needs 'when' (a condition) and 'do' (a node)")
            continue
        expression, bindings = compiler.condition(
            when, "guard condition", "a guard must test something that changes"
        )
        child = compiler.build(do)
        if expression is None or child is None:
            continue
        guards.append(Guard(expression, child, bindings))
        records.append({"when": expression.source, "do": do.to_python()})
    return guards, records
