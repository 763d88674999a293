"""Builders of the language's own nodes (composites, decorators, leaves, use, include).

Each builder takes ``(compiler, body, kind, name)``: the YAML node under the type key,
the type, and the node's unique name; it reports problems through ``compiler.error``
and returns a behaviour or None. Builders are registered by name as entry points of the
group ``eva_missions.nodes`` (pyproject.toml), exactly as a plugin's nodes would be;
this module registers nothing when imported.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any

import py_trees

from eva_missions.language.budgets import (
    MAX_INCLUDED_BYTES,
    MAX_INCLUDED_FILES,
)
from eva_missions.language.compiler import (
    IDENTIFIER,
    MAX_INCLUDE_DEPTH,
    NAME_PATTERN,
    Compiler,
    contains_placeholder,
    contains_ref,
)
from eva_missions.language.errors import MissionError, Site
from eva_missions.language.fields import literal_fields
from eva_missions.language.values import Computed, Ref
from eva_missions.language.yaml_loader import MapNode, Node, ScalarNode, SeqNode, load_yaml
from eva_missions.manifest import REQUIRED, Arg, check_value
from eva_missions.nodes import decorators, leaves
from eva_missions.nodes.for_each import ForEach
from eva_missions.nodes.parallel import Parallel
from eva_missions.nodes.scope import SubtreeScope
from eva_missions.nodes.state_machine import ABORT, DONE, StateMachine

Behaviour = py_trees.behaviour.Behaviour
_NO_BODY = "takes no arguments (write '{kind}: {{}}')"


# --------------------------------------------------------------------------- helpers


def _children(compiler: Compiler, body: Node, kind: str) -> list[Behaviour] | None:
    if not isinstance(body, SeqNode) or len(body) == 0:
        compiler.error(body, f"'{kind}' needs a non-empty list of child nodes")
        return None
    built = [compiler.build(child) for child in body]
    children = [b for b in built if b is not None]
    return children if len(children) == len(built) else None


def _decorated(compiler: Compiler, body: Node) -> Behaviour | None:
    """``invert: NODE`` or ``invert: {do: NODE}``."""
    if isinstance(body, MapNode) and body.keys() == ["do"]:
        inner = body.get("do")
        assert inner is not None  # its one key
        body = inner
    return compiler.build(body)


def _empty(compiler: Compiler, body: Node, kind: str) -> bool:
    if isinstance(body, ScalarNode) and body.value is None:
        return True
    if isinstance(body, MapNode) and len(body) == 0:
        return True
    compiler.error(body, f"'{kind}' " + _NO_BODY.format(kind=kind))
    return False


# --------------------------------------------------------------------------- composites


def build_sequence(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    children = _children(compiler, body, kind)
    if children is None:
        return None
    node = py_trees.composites.Sequence(name, memory=(kind == "sequence"))
    node.add_children(children)
    return node


def build_fallback(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    children = _children(compiler, body, kind)
    if children is None:
        return None
    node = py_trees.composites.Selector(name, memory=(kind == "fallback"))
    node.add_children(children)
    return node


def build_parallel(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    policy: Node | None = None
    children_node: Node = body
    if isinstance(body, MapNode):
        compiler._check_keys(body, ("policy", "children"), "'parallel'")
        policy = body.get("policy")
        children_node = body.get("children") or body
    children = _children(compiler, children_node, kind)
    if children is None:
        return None
    n, failures = len(children), None
    if policy is None or (isinstance(policy, ScalarNode) and policy.value == "all"):
        pass
    elif isinstance(policy, ScalarNode) and policy.value == "one":
        n = 1
    elif isinstance(policy, MapNode) and policy.keys() and set(policy.keys()) <= {"n", "failures"}:
        counts = {}
        for key in ("n", "failures"):
            value = policy.get(key)
            if value is None:
                continue
            v = value.to_python()
            if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= len(children):
                compiler.error(
                    value, f"parallel policy {key} must be an integer from 1 to {len(children)}"
                )
                return None
            counts[key] = v
        n, failures = counts.get("n", n), counts.get("failures")
    else:
        compiler.error(policy, "parallel policy must be 'all', 'one' or {n: N, failures: F}")
        return None
    return Parallel(name, children, n, failures)


def build_state_machine(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    if not isinstance(body, MapNode):
        compiler.error(body, "'state_machine' needs a mapping with 'initial' and 'states'")
        return None
    compiler._check_keys(body, ("initial", "states"), "'state_machine'")
    states_node = body.get("states")
    if not isinstance(states_node, MapNode) or len(states_node) == 0:
        compiler.error(
            states_node or body,
            "'state_machine' needs 'states': a mapping of name: {do: NODE, on: {outcome: state}}",
        )
        return None
    names = states_node.keys()
    initial_node = body.get("initial")
    initial: str | None = None
    if initial_node is None:
        compiler.error(body, "'state_machine' needs 'initial' (the first state)")
    elif not isinstance(initial_node, ScalarNode) or initial_node.value not in names:
        compiler.error(
            initial_node,
            f"initial state {initial_node.to_python()!r} is not a state "
            f"(states: {', '.join(names)})",
        )
    else:
        initial = str(initial_node.value)
    built: dict[str, Behaviour] = {}
    transitions: dict[str, dict[str, str]] = {}
    ok = initial is not None
    for state, state_node in states_node.items():
        if state in (DONE, ABORT) or not NAME_PATTERN.match(state):
            compiler.error(
                states_node.key_node(state),
                f"state name '{state}' must be {IDENTIFIER} other than done/abort",
            )
            ok = False
        child, on = _state(compiler, state, state_node, names)
        if on is not None:  # its transitions count for reachability even if its node failed
            transitions[state] = on
        if child is None or on is None:
            ok = False
            continue
        built[state] = child
    if initial is not None and len(transitions) == len(states_node):
        _check_reachable(compiler, states_node, initial, transitions)
    if not ok:
        return None
    assert initial is not None
    return StateMachine(name, initial, built, transitions)


def _state(
    compiler: Compiler, state: str, node: Node, names: list[str]
) -> tuple[Behaviour | None, dict[str, str] | None]:
    if not isinstance(node, MapNode):
        compiler.error(node, f"state '{state}' must be a mapping {{do: NODE, on: {{...}}}}")
        return None, None
    compiler._check_keys(node, ("do", "on"), f"state '{state}'")
    do = node.get("do")
    if do is None:
        compiler.error(node, f"state '{state}' needs 'do' (its node)")
        return None, None
    compiler.outcome_sets.append(set())
    child = compiler.build(do)
    written = compiler.outcome_sets.pop()
    on_node = node.get("on")
    on: dict[str, str] = {}
    if on_node is not None and not isinstance(on_node, MapNode):
        compiler.error(on_node, f"'on' of state '{state}' must map outcomes to states")
        return child, None
    targets = [*names, DONE, ABORT]
    for outcome, target in on_node.items() if on_node is not None else []:
        assert on_node is not None  # there are items
        key = on_node.key_node(outcome)
        if outcome not in ("success", "failure") and "*" not in written and outcome not in written:
            compiler.error(
                key,
                f"unknown outcome '{outcome}' in state '{state}': its node never "
                f"sets it (outcomes: success, failure"
                f"{''.join(', ' + w for w in sorted(written))})",
            )
            continue
        if not isinstance(target, ScalarNode) or target.value not in targets:
            compiler.error(
                target,
                f"unknown state {target.to_python()!r} in 'on' of state "
                f"'{state}' (states: {', '.join(targets)})",
            )
            continue
        on[outcome] = str(target.value)
    # An outcome this state maps is used up by its machine (nodes/state_machine.py); the
    # others stay on the blackboard, for the state of an enclosing machine to map.
    if compiler.outcome_sets:
        compiler.outcome_sets[-1].update(written - set(on))
    return child, on


def _check_reachable(
    compiler: Compiler, states: MapNode, initial: str, transitions: dict[str, dict[str, str]]
) -> None:
    seen = {initial}
    queue = deque([initial])
    while queue:
        for target in transitions.get(queue.popleft(), {}).values():
            if target not in seen and target not in (DONE, ABORT):
                seen.add(target)
                queue.append(target)
    for state in states.keys():
        if state not in seen:
            compiler.error(
                states.key_node(state),
                f"state '{state}' is unreachable from initial state '{initial}'",
            )


# --------------------------------------------------------------------------- decorators

_TIMES = Arg("times", "int", REQUIRED, "how many times", None, 0, 1_000_000)


def build_retry(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    values, child_node = literal_fields(compiler, body, kind, (_TIMES,))
    child = compiler.build(child_node) if child_node is not None else None
    if values is None or child is None:
        return None
    return decorators.retry(name, child, int(values["times"]))


def build_repeat(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    spec = (Arg("times", "int", REQUIRED, "successes needed (-1: forever)", None, -1, 1_000_000),)
    values, child_node = literal_fields(compiler, body, kind, spec)
    child = compiler.build(child_node) if child_node is not None else None
    if values is None or child is None:
        return None
    if values["times"] == 0:
        compiler.error(body, "'repeat' times must be at least 1 (or -1 for forever)")
        return None
    return decorators.repeat(name, child, int(values["times"]))


def _timed(kind: str, field: str, minimum: float) -> Arg:
    return Arg(field, "float", REQUIRED, f"{kind} length in sim seconds", "s", minimum, 1e7)


def build_timeout(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    values, child_node = literal_fields(compiler, body, kind, (_timed(kind, "seconds", 0.0),))
    child = compiler.build(child_node) if child_node is not None else None
    if values is None or child is None:
        return None
    cls = decorators.Timeout if kind == "timeout" else decorators.Delay
    return cls(name, child, float(values["seconds"]))


def build_rate(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    values, child_node = literal_fields(compiler, body, kind, (_timed(kind, "period", 0.001),))
    child = compiler.build(child_node) if child_node is not None else None
    if values is None or child is None:
        return None
    return decorators.Rate(name, child, float(values["period"]))


def build_simple_decorator(
    compiler: Compiler, body: Node, kind: str, name: str
) -> Behaviour | None:
    child = _decorated(compiler, body)
    if child is None:
        return None
    make = {
        "invert": decorators.invert,
        "force_success": decorators.force_success,
        "force_failure": decorators.force_failure,
    }[kind]
    return make(name, child)


def build_once(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    if isinstance(body, MapNode) and "do" in body:
        spec = (
            Arg(
                "until",
                "enum",
                "completion",
                "completion | success",
                choices=("completion", "success"),
            ),
        )
        values, child_node = literal_fields(compiler, body, kind, spec)
        child = compiler.build(child_node) if child_node is not None else None
        if values is None or child is None:
            return None
        return decorators.once(name, child, values["until"] == "completion")
    child = compiler.build(body)
    return None if child is None else decorators.once(name, child)


def build_for_each(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    if not isinstance(body, MapNode):
        compiler.error(body, "'for_each' needs {items: $list, as: var, do: NODE}")
        return None
    compiler._check_keys(body, ("items", "as", "do"), "'for_each'")
    ok = True
    for key in ("items", "as", "do"):
        if body.get(key) is None:
            compiler.error(body, f"'for_each' needs '{key}'")
            ok = False
    if not ok:
        return None
    as_node, items_node, do = body.get("as"), body.get("items"), body.get("do")
    assert as_node is not None and items_node is not None and do is not None
    var = as_node.to_python()
    if not isinstance(var, str) or not NAME_PATTERN.match(var):
        compiler.error(as_node, f"'for_each' as must be a variable name: {IDENTIFIER}")
        return None
    if not compiler.writable(as_node, var, "'for_each' variable"):
        return None
    items = compiler.value(items_node)
    if not compiler.has_ref(items) and not isinstance(items, list):
        compiler.error(items_node, "'for_each' items must be a list or a $variable")
        return None
    compiler.define(var)
    child = compiler.build(do)
    return None if child is None else ForEach(name, child, items, var)


# --------------------------------------------------------------------------- leaves


def build_constant(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    if not _empty(compiler, body, kind):
        return None
    return leaves.Succeed(name) if kind == "succeed" else leaves.Running(name)


def build_fail(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    if isinstance(body, ScalarNode):
        reason = "failed" if body.value is None else str(body.value)
        return leaves.Fail(name, reason)
    spec = (Arg("reason", "str", "failed", "why"),)
    values, _ = literal_fields(compiler, body, kind, spec, None)
    return None if values is None else leaves.Fail(name, values["reason"])


def build_wait(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    arg = _timed(kind, "seconds", 0.0)
    if isinstance(body, ScalarNode):
        value = compiler.value(body)
        if contains_placeholder(value):
            return leaves.Wait(name, 0.0)
        problem = (
            "'seconds' must be a literal or a parameter"
            if contains_ref(value)
            else check_value(arg, value)
        )
        if problem:
            compiler.error(body, f"'wait': {problem}")
            return None
        return leaves.Wait(name, float(value))
    values, _ = literal_fields(compiler, body, kind, (arg,), None)
    return None if values is None else leaves.Wait(name, float(values["seconds"]))


def build_log(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    level = "info"
    message: Node | None = body
    if isinstance(body, MapNode):
        compiler._check_keys(body, ("message", "level"), "'log'")
        level_node = body.get("level")
        if level_node is not None:
            level = str(level_node.to_python())
            if level not in ("info", "warn", "error"):
                compiler.error(level_node, "'log' level must be info, warn or error")
                return None
        message = body.get("message")
        if message is None:
            compiler.error(body, "'log' needs 'message'")
            return None
    assert message is not None
    template, bindings = compiler.expression(message, "log message", template=True)
    if template is None:
        return None
    return leaves.Log(name, template, level, bindings)


def build_set(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    if not isinstance(body, MapNode) or len(body) == 0:
        compiler.error(body, "'set' needs a mapping of variable: value")
        return None
    values: dict[str, Any] = {}
    for key, node in body.items():
        if not NAME_PATTERN.match(key):
            compiler.error(body.key_node(key), f"variable name '{key}' must be {IDENTIFIER}")
            continue
        if not compiler.writable(body.key_node(key), key, "variable"):
            continue
        computed = _computed(compiler, node, key)
        if computed is False:
            continue
        values[key] = compiler.value(node) if computed is None else computed
        compiler.define(key)
        if key == "outcome" and compiler.outcome_sets:
            written = values[key] if isinstance(values[key], str) else "*"
            compiler.outcome_sets[-1].add(written)  # the innermost state; see _state
    return leaves.SetVars(name, values) if len(values) == len(body) else None


def _computed(compiler: Compiler, node: Node, key: str) -> Computed | bool | None:
    """``{expr: EXPR}`` as a ``set`` value: a Computed (False after an error); else None.

    Only a mapping whose one key is ``expr`` computes; any other mapping is stored as data.
    """
    if not isinstance(node, MapNode) or list(node.keys()) != ["expr"]:
        return None
    expr = node.get("expr")
    assert expr is not None  # the one key is 'expr'
    expression, bindings = compiler.expression(expr, f"set {key}")
    if expression is None:
        return False
    return Computed(expression, bindings)


def build_check(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    expression, bindings = compiler.condition(
        body, "check", "write 'succeed' or 'fail' for a fixed outcome"
    )
    if expression is None:
        return None
    return leaves.Check(name, expression, bindings)


# --------------------------------------------------------------------------- use / include


def build_use(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    with_node, outputs_node = compiler.take_with(), compiler.take_outputs()
    unit = compiler.unit
    assert unit is not None
    if not isinstance(body, ScalarNode) or not isinstance(body.value, str):
        compiler.error(body, "'use' needs a subtree name")
        return None
    subtree = unit.subtrees.get(body.value)
    if subtree is None:
        known = ", ".join(unit.subtrees) or "none"
        compiler.error(body, f"unknown subtree '{body.value}' (subtrees: {known})")
        return None
    built = _build_subtree(compiler, unit, body.value, subtree, with_node, body, outputs_node)
    return _labelled(built, f"use {body.value}")


def _labelled(built: Behaviour | None, origin: str) -> Behaviour | None:
    """Mark the root of an expanded ``use`` / ``include`` with where it came from
    (``eva show`` prints it: ``sequence_2  [use look]``)."""
    if built is not None:
        built.origin = origin  # type: ignore[attr-defined]
    return built


def _build_subtree(
    compiler: Compiler,
    unit: Any,
    name: str,
    subtree: MapNode,
    with_node: Node | None,
    where: Node,
    outputs_node: Node | None = None,
) -> Behaviour | None:
    """A used subtree: its root built with its parameters, inside its own blackboard
    scope (``eva_missions.nodes.scope``); its declared outputs written to the caller."""
    key = (unit.resolved, name)
    if key in compiler.subtree_stack:
        chain = " -> ".join(
            n for _, n in [*compiler.subtree_stack[compiler.subtree_stack.index(key) :], key]
        )
        compiler.error(where, f"subtree cycle: {chain}")
        return None
    compiler.used_subtrees.add(key)
    if not compiler.spend("use", where):
        return None
    specs = compiler.param_specs(subtree.get("params"))
    values = compiler.bind_params(specs, with_node, where, what=f"subtree '{name}'")
    declared = compiler.declared_outputs(subtree, name)
    remap = _output_map(compiler, outputs_node, declared, name)
    root = subtree.get("root")
    assert root is not None
    params = {**unit.bound, **values}
    compiler.subtree_stack.append(key)
    try:
        built = compiler.build_scoped(unit, name, params, root, declared, subtree)
    finally:
        compiler.subtree_stack.pop()
    for output in declared:
        compiler.define(remap[output])
    if built is None:
        return None
    imports = frozenset().union(
        *(_ref_names(v) for v in params.values() if compiler.has_ref(v))
    )  # memoised: big literals once
    return SubtreeScope(compiler.unique_name(name), built, remap, imports)


def _output_map(
    compiler: Compiler, node: Node | None, declared: list[str], name: str
) -> dict[str, str]:
    """Declared output -> the caller's variable: ``outputs: {photo: first_photo}`` at the
    ``use`` renames, an output not named there keeps its own name."""
    remap = {output: output for output in declared}
    if node is None:
        return remap
    if not isinstance(node, MapNode):
        compiler.error(
            node,
            "'outputs' of a 'use' must map the subtree's outputs to "
            "variables, e.g. {photo: first_photo}",
        )
        return remap
    for key, value in node.items():
        target = value.value if isinstance(value, ScalarNode) else None
        if key not in declared:
            known = ", ".join(declared) or "none"
            compiler.error(
                node.key_node(key), f"subtree '{name}' has no output '{key}' (outputs: {known})"
            )
        elif not isinstance(target, str) or not NAME_PATTERN.match(target):
            compiler.error(value, f"output '{key}' must go to a variable name")
        elif compiler.writable(value, target, "output"):
            remap[key] = target
    return remap


def _ref_names(value: Any) -> set[str]:
    """The blackboard variables a parameter value refers to (read from the caller)."""
    if isinstance(value, Ref):
        return {value.name}
    if isinstance(value, dict):
        return set().union(*(_ref_names(v) for v in value.values())) if value else set()
    if isinstance(value, (list, tuple)):
        return set().union(*(_ref_names(v) for v in value)) if value else set()
    bindings = getattr(value, "bindings", None)  # a computed or template value
    return _ref_names(bindings) if isinstance(bindings, dict) else set()


def build_include(compiler: Compiler, body: Node, kind: str, name: str) -> Behaviour | None:
    with_node, outputs_node = compiler.take_with(), compiler.take_outputs()
    subtree_name: str | None = None
    file_node: Node | None = body
    if isinstance(body, MapNode):
        compiler._check_keys(body, ("file", "subtree"), "'include'")
        file_node = body.get("file")
        sub = body.get("subtree")
        if sub is not None:
            subtree_name = str(sub.to_python())
    if (
        not isinstance(file_node, ScalarNode)
        or not isinstance(file_node.value, str)
        or not file_node.value
    ):
        compiler.error(file_node or body, "'include' needs a relative file path")
        return None
    unit = compiler.unit
    assert unit is not None
    if not compiler.spend("include", file_node):
        return None
    path = _include_path(compiler, unit.path, file_node)
    if path is None:
        return None
    if path == unit.path.resolve() and subtree_name is not None:
        compiler.error(
            file_node,
            f"'include' of this very file: its own subtree is 'use: {subtree_name}'",
        )
        return None
    if path in compiler.include_stack:
        chain = [*compiler.include_stack[compiler.include_stack.index(path) :], path]
        compiler.error(file_node, "include cycle: " + " -> ".join(p.name for p in chain))
        return None
    if len(compiler.include_stack) >= MAX_INCLUDE_DEPTH:
        compiler.error(
            file_node,
            f"includes nested too deeply (more than {MAX_INCLUDE_DEPTH} "
            "files; budget MAX_INCLUDE_DEPTH)",
        )
        return None
    compiler.open_include(Site(file_node.file, file_node.line, file_node.col))
    try:
        doc = _load_included(compiler, path, file_node)
    finally:
        compiler.close_include()
    if doc is None:
        return None
    if not isinstance(doc, MapNode):
        compiler.error(file_node, f"included file '{file_node.value}' is not a mission mapping")
        return None
    compiler.include_stack.append(path)
    compiler.open_include(Site(file_node.file, file_node.line, file_node.col))
    try:
        built = _build_included(
            compiler, doc, Path(path), subtree_name, with_node, body, outputs_node
        )
    finally:
        compiler.close_include()
        compiler.include_stack.pop()
    origin = f"include {file_node.value}" + (f" subtree {subtree_name}" if subtree_name else "")
    return _labelled(built, origin)


def _include_path(compiler: Compiler, including: Path, file_node: ScalarNode) -> Path | None:
    """The file an ``include`` names, if it is inside an allowed folder, else None (reported).

    The path is relative to the including file; it must stay, symlinks resolved, inside the
    including file's folder or a library folder. A path outside gets one message whatever
    is there, so that a mission cannot probe the machine's files through its errors.

    A mission compiled from memory (``compile_document``: an HTTP request) has no folder of
    its own, whatever its origin name says: its includes are looked up in the library
    folders only.
    """
    text = str(file_node.value)
    library = [p.resolve() for p in compiler.library]
    in_memory = compiler.text is not None and including == compiler.path
    bases = library if in_memory else [including.parent]
    roots = library if in_memory else [including.resolve().parent, *library]
    found: list[Path] = []
    if "\0" not in text and not Path(text).is_absolute() and not text.startswith("~"):
        for base in bases:
            try:
                path = (base / text).resolve()
            except (OSError, RuntimeError, ValueError):  # a symlink loop, a name too long
                continue
            if any(path.is_relative_to(root) for root in roots):
                found.append(path)
    if not found:
        compiler.error(file_node, f"cannot include '{text}': outside the mission folder")
        return None
    return next((p for p in found if p.is_file()), found[0])


def _load_included(compiler: Compiler, path: Path, file_node: ScalarNode) -> Node | None:
    """The included file's YAML, loaded once per compilation within the include budgets."""
    if path in compiler.included:  # loaded already (None: its problems were reported)
        return compiler.included[path]
    text = str(file_node.value)
    if not path.is_file():
        if path.is_dir():
            why = "a folder, not a file"
        else:  # a pipe or a device is there, or nothing
            why = "not a regular file" if path.exists() else "no such file"
        compiler.error(file_node, f"cannot read included file '{text}': {why}")
        return None
    compiler.included[path] = None
    if len(compiler.included) >= MAX_INCLUDED_FILES:
        compiler.error(
            file_node,
            f"too many included files: more than {MAX_INCLUDED_FILES} (budget MAX_INCLUDED_FILES)",
        )
        return None
    try:
        size = path.stat().st_size
        if compiler.included_bytes + size > MAX_INCLUDED_BYTES:
            compiler.error(
                file_node,
                f"included files too large: more than "
                f"{MAX_INCLUDED_BYTES} bytes (budget MAX_INCLUDED_BYTES)",
            )
            return None
        doc = load_yaml(path, budget=compiler.parse_budget)
    except MissionError as exc:
        for diagnostic in exc.diagnostics:
            compiler.add_diagnostic(diagnostic)
        return None
    except OSError as exc:
        compiler.error(file_node, f"cannot read included file '{text}': {exc.strerror or exc}")
        return None
    compiler.included_bytes += size
    compiler.included[path] = doc
    return doc


def _split_with(
    with_node: Node | None, file_params: dict[str, Any], subtree: MapNode
) -> tuple[Node | None, Node | None]:
    """``with:`` of an included subtree: keys naming a parameter of the included *file*
    (and not of the subtree) set the file's parameter; the rest go to the subtree."""
    if not isinstance(with_node, MapNode):
        return None, with_node
    own = subtree.get("params")
    own_names = set(own.keys()) if isinstance(own, MapNode) else set()
    to_file = [
        (k, v)
        for k, v in with_node.pairs
        if str(k.value) in file_params and str(k.value) not in own_names
    ]
    rest = [(k, v) for k, v in with_node.pairs if (k, v) not in to_file]
    file_node = MapNode(with_node.file, with_node.line, with_node.col, tuple(to_file))
    rest_node = MapNode(with_node.file, with_node.line, with_node.col, tuple(rest))
    return (file_node if to_file else None), rest_node


def _build_included(
    compiler: Compiler,
    doc: MapNode,
    path: Path,
    subtree_name: str | None,
    with_node: Node | None,
    where: Node,
    outputs_node: Node | None = None,
) -> Behaviour | None:
    # Only the included file's params, subtrees and root are used (its guards do not run).
    unit = compiler.load_unit(doc, path)
    if subtree_name is not None:
        subtree = unit.subtrees.get(subtree_name)
        if subtree is None:
            unit.bound = compiler.bind_params(unit.params, None, where, what=f"'{path.name}'")
            known = ", ".join(unit.subtrees) or "none"
            compiler.error(
                where, f"'{path.name}' has no subtree '{subtree_name}' (subtrees: {known})"
            )
            return None
        file_with, subtree_with = _split_with(with_node, unit.params, subtree)
        unit.bound = compiler.bind_params(unit.params, file_with, where, what=f"'{path.name}'")
        return _build_subtree(
            compiler, unit, subtree_name, subtree, subtree_with, where, outputs_node
        )
    if outputs_node is not None:
        compiler.error(
            outputs_node,
            "'outputs' goes with an included subtree "
            "(include: {file: F, subtree: S}); a file's root "
            "shares the including mission's variables",
        )
    unit.bound = compiler.bind_params(unit.params, with_node, where, what=f"'{path.name}'")
    root = doc.get("root")
    if root is None:
        compiler.error(where, f"included file '{path.name}' has no 'root'")
        return None
    return compiler.build_in(unit, dict(unit.bound), root)
