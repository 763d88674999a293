"""Reading a node's literal fields: the part of building that every builder shares.

A field is literal when it is written in the file or comes from a parameter; a
blackboard reference (``$var``) is refused because the value is needed at build time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from eva_missions.language.yaml_loader import MapNode, Node
from eva_missions.manifest import Arg

if TYPE_CHECKING:
    from eva_missions.language.compiler import Compiler


def literal_fields(
    compiler: Compiler, body: Node, kind: str, spec: tuple[Arg, ...], child_key: str | None = "do"
) -> tuple[dict[str, Any] | None, Node | None]:
    """Literal fields of a node body (parameters substituted, no blackboard refs) + child."""
    if not isinstance(body, MapNode):
        fields = ", ".join([a.name for a in spec] + ([child_key] if child_key else []))
        compiler.error(body, f"'{kind}' needs a mapping with {fields}")
        return None, None
    allowed = tuple(a.name for a in spec) + ((child_key,) if child_key else ())
    compiler._check_keys(body, allowed, f"'{kind}'")
    values: dict[str, Any] = {}
    ok = True
    for arg in spec:
        node = body.get(arg.name)
        if node is None:
            if arg.required:
                compiler.error(body, f"'{kind}' needs '{arg.name}' ({arg.doc})")
                ok = False
            else:
                values[arg.name] = arg.default
            continue
        value = compiler.value(node)
        if compiler.has_placeholder(value):  # a parameter already reported as wrong
            values[arg.name] = arg.min if arg.min is not None else arg.default
            continue
        if compiler.has_ref(value):
            compiler.error(node, f"'{kind}' {arg.name} must be a literal or a parameter")
            ok = False
            continue
        problem = compiler.check(arg, value)
        if problem:
            compiler.error(node, f"'{kind}': {problem}")
            ok = False
            continue
        values[arg.name] = value
    child = None
    if child_key is not None:
        child = body.get(child_key)
        if child is None:
            compiler.error(body, f"'{kind}' needs '{child_key}' (the node it decorates)")
            ok = False
    return (values if ok else None), child
