"""Mission file -> py_trees tree: the loader's marked nodes, checked against manifests.

The compiler walks the marked YAML tree once; every problem becomes a ``Diagnostic``
(``FILE:LINE:COL: message``) and all of them are reported together. Nodes are
single-key mappings; composites and the language's own nodes are built by
``NODE_BUILDERS``, every other key must be a registered skill.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import py_trees

from eva_missions.language.errors import Diagnostic, MissionError
from eva_missions.language.values import Ref, parse_ref
from eva_missions.language.yaml_loader import MapNode, Node, ScalarNode, SeqNode, load_yaml
from eva_missions.manifest import Manifest, check_value, skill_registry

MISSION_KEYS = ("mission", "description", "params", "root")


@dataclass
class Mission:
    name: str
    path: Path
    description: str = ""
    params: dict[str, Any] = field(default_factory=dict)


@dataclass
class CompiledMission:
    mission: Mission
    tree: py_trees.trees.BehaviourTree

    @property
    def root(self) -> py_trees.behaviour.Behaviour:
        return self.tree.root


Builder = Callable[["Compiler", Node, str], "py_trees.behaviour.Behaviour | None"]
NODE_BUILDERS: dict[str, Builder] = {}


def node_builder(name: str) -> Callable[[Builder], Builder]:
    def register(fn: Builder) -> Builder:
        NODE_BUILDERS[name] = fn
        return fn

    return register


class Compiler:
    def __init__(self, path: str | Path, overrides: dict[str, Any] | None = None) -> None:
        self.path = Path(path)
        self.file = str(path)
        self.overrides = dict(overrides or {})
        self.registry: dict[str, Manifest] = skill_registry()
        self.diagnostics: list[Diagnostic] = []
        self.params: dict[str, Any] = {}
        self._names: dict[str, int] = {}

    # -- entry point ------------------------------------------------------------------------
    def compile(self) -> CompiledMission:
        doc = load_yaml(self.path)  # raises MissionError on YAML faults
        if not isinstance(doc, MapNode):
            raise doc.error("a mission file must be a mapping with 'mission' and 'root'")
        self._check_keys(doc, MISSION_KEYS, "mission file")
        name = self._mission_name(doc)
        self.params = self._params(doc)
        root_node = doc.get("root")
        root = None
        if root_node is None:
            self.error(doc, "missing 'root' (the mission's top node)")
        else:
            root = self.build(root_node)
        if self.diagnostics:
            raise MissionError(self.diagnostics)
        assert root is not None
        description = doc.get("description")
        mission = Mission(
            name, self.path, str(description.to_python()) if description else "", self.params
        )
        return CompiledMission(mission, py_trees.trees.BehaviourTree(root))

    # -- diagnostics ---------------------------------------------------------------------------
    def error(self, node: Node, message: str) -> None:
        self.diagnostics.append(node.diagnostic(message))

    def _check_keys(self, node: MapNode, allowed: tuple[str, ...], what: str) -> None:
        for key in node.keys():
            if key not in allowed:
                self.error(
                    node.key_node(key),
                    f"unknown key '{key}' in {what} (allowed: {', '.join(allowed)})",
                )

    # -- header ------------------------------------------------------------------------------------
    def _mission_name(self, doc: MapNode) -> str:
        node = doc.get("mission")
        if node is None:
            self.error(doc, "missing 'mission' (the mission's name)")
            return self.path.stem
        if not isinstance(node, ScalarNode) or not isinstance(node.value, str) or not node.value:
            self.error(node, "'mission' must be a non-empty name")
            return self.path.stem
        return node.value

    def _params(self, doc: MapNode) -> dict[str, Any]:
        params: dict[str, Any] = {}
        node = doc.get("params")
        if node is not None and not isinstance(node, MapNode):
            self.error(node, "'params' must be a mapping of name: value")
        elif node is not None:
            for key, value in node.items():
                params[key] = value.to_python()
        for key, value in self.overrides.items():
            if key not in params:
                known = ", ".join(params) or "none"
                self.diagnostics.append(
                    Diagnostic(
                        self.file,
                        1,
                        1,
                        f"--param {key}: the mission has no parameter '{key}' (parameters: {known})",
                    )
                )
            else:
                params[key] = value
        return params

    # -- nodes -------------------------------------------------------------------------------------
    def unique_name(self, base: str) -> str:
        count = self._names.get(base, 0) + 1
        self._names[base] = count
        return base if count == 1 else f"{base}_{count}"

    def build(self, node: Node) -> py_trees.behaviour.Behaviour | None:
        if not isinstance(node, MapNode) or len(node) != 1:
            self.error(
                node,
                "a node must be a mapping with exactly one key (its type), e.g. 'navigate: {goal: [1, 2]}'",
            )
            return None
        kind, body = next(node.items())
        builder = NODE_BUILDERS.get(kind)
        if builder is not None:
            return builder(self, body, kind)
        manifest = self.registry.get(kind)
        if manifest is None:
            known = ", ".join(sorted([*NODE_BUILDERS, *self.registry]))
            self.error(node.key_node(kind), f"unknown node '{kind}' (known: {known})")
            return None
        return self.build_skill(manifest, body)

    def build_skill(self, manifest: Manifest, body: Node) -> py_trees.behaviour.Behaviour | None:
        if isinstance(body, ScalarNode) and body.value is None:
            body = MapNode(body.file, body.line, body.col, ())
        if not isinstance(body, MapNode):
            self.error(body, f"arguments of '{manifest.name}' must be a mapping")
            return None
        args: dict[str, Any] = {}
        for key, value_node in body.items():
            arg = manifest.arg(key)
            if arg is None:
                known = ", ".join(a.name for a in manifest.args) or "none"
                self.error(
                    body.key_node(key),
                    f"'{manifest.name}' has no argument '{key}' (arguments: {known})",
                )
                continue
            value = self.value(value_node)
            if not _contains_ref(value):
                problem = check_value(arg, value)
                if problem:
                    self.error(value_node, problem)
                    continue
            args[key] = value
        for arg in manifest.args:
            if arg.required and arg.name not in args and body.get(arg.name) is None:
                self.error(
                    body, f"'{manifest.name}' needs argument '{arg.name}' ({arg.doc or arg.type})"
                )
        assert manifest.factory is not None
        return manifest.factory(self.unique_name(manifest.name), args)

    def value(self, node: Node) -> Any:
        """Plain data with ``$name`` parameters substituted and other ``$name`` as Refs."""
        if isinstance(node, ScalarNode):
            if isinstance(node.value, str) and node.value.startswith("$"):
                ref = parse_ref(node.value)
                if ref is None:
                    self.error(
                        node, f"'{node.value}' is not a valid reference ($name or $name.field)"
                    )
                    return None
                if ref.name in self.params:
                    return ref.lookup(self.params) if ref.path else self.params[ref.name]
                return ref
            return node.value
        if isinstance(node, SeqNode):
            return [self.value(item) for item in node]
        if isinstance(node, MapNode):
            return {key: self.value(value) for key, value in node.items()}
        return node.to_python()

    def children(self, body: Node, kind: str) -> list[py_trees.behaviour.Behaviour]:
        if not isinstance(body, SeqNode) or len(body) == 0:
            self.error(body, f"'{kind}' needs a non-empty list of child nodes")
            return []
        built = [self.build(child) for child in body]
        return [child for child in built if child is not None]


def _contains_ref(value: Any) -> bool:
    if isinstance(value, Ref):
        return True
    if isinstance(value, list):
        return any(_contains_ref(v) for v in value)
    if isinstance(value, dict):
        return any(_contains_ref(v) for v in value.values())
    return False


@node_builder("sequence")
def _sequence(compiler: Compiler, body: Node, kind: str) -> py_trees.behaviour.Behaviour:
    node = py_trees.composites.Sequence(compiler.unique_name(kind), memory=True)
    node.add_children(compiler.children(body, kind))
    return node


@node_builder("fallback")
def _fallback(compiler: Compiler, body: Node, kind: str) -> py_trees.behaviour.Behaviour:
    node = py_trees.composites.Selector(compiler.unique_name(kind), memory=True)
    node.add_children(compiler.children(body, kind))
    return node


def compile_mission(path: str | Path, params: dict[str, Any] | None = None) -> CompiledMission:
    """Compile a mission file; raises MissionError with every problem found."""
    return Compiler(path, params).compile()
