"""Mission file -> py_trees tree: the loader's marked nodes, checked against manifests.

The compiler walks the marked YAML tree once; every problem becomes a ``Diagnostic``
(``FILE:LINE:COL: message``) and all of them are reported together, sorted by position.
A node is a mapping with exactly one *type* key (a node type or a skill of the
``Registry`` the compiler is handed, see :mod:`eva_missions.registry`) plus optional
modifiers: ``name`` (a readable base name), ``on_failure`` (a failure policy) and, for
``use``/``include``, ``with``. A problem inside an included file is reported with the
chain of includes that leads to it, starting in the file the user named.

Names: ``$name`` that is a parameter (the subtree's own first, then its file's mission
parameters) is substituted at compile time; any other ``$name`` is a ``Ref`` read from
the blackboard at run time and must be defined somewhere in the mission (a skill's
``output:``, a ``set`` variable, a ``for_each`` variable, or a built-in). Expressions
(``check``, ``when``, ``log`` templates) follow the same rule for their free names.
The language's own nodes are built in :mod:`eva_missions.language.builders`.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal, overload

import py_trees
import yaml

from eva_missions.alarms import TRIGGER_KEYS, TriggerError, trigger_of
from eva_missions.context import RESERVED_NAMES
from eva_missions.language import budgets
from eva_missions.language.budgets import SizeMemo, reaches
from eva_missions.language.errors import Diagnostic, MissionError, Site
from eva_missions.language.expressions import (
    Expression,
    ExpressionError,
    Template,
    parse_expression,
    parse_template,
)
from eva_missions.language.modifiers import build_guards, wrap_policy
from eva_missions.language.params import ParamSpec, is_typed, miskeyed, typed_spec
from eva_missions.language.suggest import did_you_mean, nearest
from eva_missions.language.values import Ref, ResolveError, parse_ref
from eva_missions.language.yaml_loader import (
    FILE_TOO_LARGE,
    MAX_FILE_BYTES,
    MapNode,
    Node,
    ParseBudget,
    ScalarNode,
    SeqNode,
    load_yaml,
    load_yaml_text,
)
from eva_missions.manifest import REQUIRED, Arg, Manifest, check_value
from eva_missions.registry import Registry, default_registry

MISSION_KEYS = (
    "mission",
    "description",
    "params",
    "teleop_override",
    "guards",
    "triggers",
    "subtrees",
    "root",
)
SUBTREE_KEYS = ("params", "outputs", "root", "description")
MODIFIERS = ("name", "on_failure", "with", "outputs")
BUILTIN_NAMES = frozenset(
    {"battery", "robot", "time", "last_failure", "outcome", "comms_age", "goto_goals", "answer"}
)
"""Names every mission may read: robot state from the backend, and failure bookkeeping."""
LIBRARY_ENV = "EVA_MISSION_LIBRARY"
"""Environment variable: folders (``:``-separated) that ``include`` may also read from."""
MAX_NODE_DEPTH = 120
"""Deepest nesting of nodes (through subtrees and includes) the compiler accepts."""
MAX_INCLUDE_DEPTH = 16
NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
# What NAME_PATTERN allows, for the messages that refuse a name.
IDENTIFIER = "an identifier (ASCII letters, digits and '_', starting with a letter)"


class Placeholder(Ref):
    """Stands for a parameter whose value is missing or wrong (already reported): nodes
    that need a literal accept it silently, so one mistake gives one message."""


@dataclass
class Mission:
    """What the executive needs besides the tree; ``guards``/``triggers`` as plain data."""

    name: str
    path: Path
    description: str = ""
    params: dict[str, Any] = field(default_factory=dict)
    teleop_override: bool = False
    guards: list[dict[str, Any]] = field(default_factory=list)
    triggers: list[dict[str, Any]] = field(default_factory=list)
    param_specs: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass
class CompiledMission:
    mission: Mission
    tree: py_trees.trees.BehaviourTree
    # A library: subtrees only, no ``root`` (included from missions; ``eva validate``
    # checks its subtrees; ``eva run`` refuses it). Its tree is one ``succeed``.
    library: bool = False

    @property
    def root(self) -> py_trees.behaviour.Behaviour:
        return self.tree.root


@dataclass
class Param:
    spec: ParamSpec
    default: Any  # REQUIRED when it has none
    node: Node


@dataclass
class Unit:
    """One mission file as a source of nodes: its parameters and subtrees."""

    path: Path
    doc: MapNode
    params: dict[str, Param]
    subtrees: dict[str, MapNode]
    bound: dict[str, Any] = field(default_factory=dict)  # its mission params' values
    resolved: Path = field(init=False)  # ``path`` resolved once (subtree keys)

    def __post_init__(self) -> None:
        self.resolved = self.path.resolve()


Read = tuple[Node, str, str, tuple[Site, ...]]  # where, name, "ref"|"expr", include sites


@dataclass
class Scope:
    """One subtree being built: the variables it writes and the names it reads, to check
    that it reads only what it is given (its parameters), writes, or every scope shares
    (``eva_missions.nodes.scope``)."""

    subtree: str
    defined: set[str] = field(default_factory=set)
    reads: list[Read] = field(default_factory=list)


class Compiler:
    def __init__(
        self,
        path: str | Path,
        overrides: dict[str, Any] | None = None,
        library: list[Path] | None = None,
        text: str | None = None,
        registry: Registry | None = None,
    ) -> None:
        """``text``: the mission's YAML already in memory (``path`` then only names it in
        diagnostics and anchors relative includes). ``registry``: the skills and node
        types the mission may use (default: those installed, ``default_registry()``)."""
        self.path = Path(path)
        self.file = str(path)
        self.text = text
        self.overrides = dict(overrides or {})
        self.goal_check: Callable[[Any], str | None] | None = None  # eva validate --world
        self.plugins = registry if registry is not None else default_registry()
        self.registry: dict[str, Manifest] = self.plugins.skills
        self.diagnostics: list[Diagnostic] = []
        self.params: dict[str, Any] = {}  # the current scope's parameter values
        self.unit: Unit | None = None
        self.known_vars: set[str] = set(BUILTIN_NAMES)
        # (where, name, "ref"|"expr", the include sites open when it was seen)
        self.names_to_check: list[Read] = []
        self.scopes: list[Scope] = []  # the subtrees being built, innermost last
        self.scoped_names: dict[str, str] = {}  # a subtree's own variable -> the subtree
        self._scope_reported: set[tuple[int, str]] = set()
        self.outcome_sets: list[set[str]] = []  # custom outcomes written, per open state
        self.include_stack: list[Path] = []
        self.include_sites: list[Site] = []  # the open includes' places, outermost first
        self.subtree_stack: list[tuple[Path, str]] = []
        self.used_subtrees: set[tuple[Path, str]] = set()
        self._names: dict[str, int] = {}
        self._labels: dict[str, ScalarNode] = {}  # explicit names: where each was first given
        self._depth = 0
        # Budgets (eva_missions.language.budgets): what this compilation has spent.
        self.library = [Path(p) for p in (library if library is not None else _library_env())]
        self.nodes_built = 0
        self.expansions = {"use": 0, "include": 0}
        self.included: dict[Path, Node | None] = {}  # each included file loaded once
        self.included_bytes = 0
        self.parse_budget = ParseBudget()  # the slow parser's, main file and includes
        self.dropped_diagnostics = 0
        self.sizes = SizeMemo()
        # Memos by identity, so that a subtree expanded 5000 times costs its size once
        # per distinct value, not per expansion (each entry keeps its key object alive).
        self._literal: dict[int, tuple[Node, bool, Any]] = {}  # node -> pure?, value
        self._flags: dict[tuple[int, str], tuple[Any, bool]] = {}
        self._checks: dict[tuple[int, int], tuple[Any, Any, str | None]] = {}
        self._specs: dict[int, tuple[Node, dict[str, Param]]] = {}
        self._exhausted = False  # MAX_COMPILED_NODES reached: build nothing more

    # -- entry point ------------------------------------------------------------------------
    def compile(self) -> CompiledMission:
        # raises MissionError on YAML faults
        budget = self.parse_budget
        doc = (
            load_yaml(self.path, budget=budget)
            if self.text is None
            else load_yaml_text(self.text, self.file, budget=budget)
        )
        if not isinstance(doc, MapNode):
            raise doc.error("a mission file must be a mapping with 'mission' and 'root'")
        self.include_stack = [self.path.resolve()]
        self._check_keys(doc, MISSION_KEYS, "mission file")
        name = self._mission_name(doc)
        description = doc.get("description")
        if description is not None and not (
            isinstance(description, ScalarNode) and isinstance(description.value, str)
        ):
            self.error(
                description, "'description' must be text (the report and the console show it)"
            )
        unit = self.load_unit(doc, self.path)
        unit.bound = self.bind_params(unit.params, None, doc, overrides=self.overrides)
        self.unit, self.params = unit, dict(unit.bound)
        root_node = doc.get("root")
        root: py_trees.behaviour.Behaviour | None = None
        library = root_node is None and doc.get("subtrees") is not None
        if library:
            from eva_missions.nodes.leaves import Succeed

            root = Succeed(self.unique_name("library"))
        elif root_node is None:
            self.error(
                doc,
                "missing 'root' (the mission's top node; a library of subtrees "
                "has 'subtrees' and no root)",
            )
        else:
            root = self.build(root_node)
        guards, guard_records = build_guards(self, doc.get("guards"))
        self._check_unused_subtrees(unit)
        teleop = self._teleop(doc)
        triggers = self._triggers(doc)
        if not self._exhausted:  # names defined in what was never built would look missing
            self._check_names()
        if self.diagnostics:
            raise MissionError(self._sorted_diagnostics())
        assert root is not None
        root = self._wrap(root, guards, teleop)
        description = doc.get("description")
        mission = Mission(
            name,
            self.path,
            str(description.to_python()) if description else "",
            dict(unit.bound),
            teleop,
            guard_records,
            triggers,
            {k: p.spec.to_record() for k, p in unit.params.items()},
        )
        return CompiledMission(mission, py_trees.trees.BehaviourTree(root), library)

    def _wrap(
        self, root: py_trees.behaviour.Behaviour, guards: list[Any], teleop: bool
    ) -> py_trees.behaviour.Behaviour:
        from eva_missions.nodes.guards import Guarded
        from eva_missions.nodes.teleop import TeleopOverride

        if guards:
            root = Guarded(self.unique_name("guards"), root, guards)
        if teleop:
            root = TeleopOverride(self.unique_name("teleop_override"), root)
        return root

    # -- diagnostics ---------------------------------------------------------------------------
    def error(self, node: Node | None, message: str) -> None:
        if node is None:
            self.add_diagnostic(Diagnostic(self.file, 1, 1, message))
        else:
            self.add_diagnostic(node.diagnostic(message))

    def add_diagnostic(self, diagnostic: Diagnostic, sites: tuple[Site, ...] | None = None) -> None:
        """Keep ``diagnostic`` unless MAX_DIAGNOSTICS are kept already (then count it).

        A problem inside an included file gets the include chain that leads to it
        (``sites``: the includes open when it was found; default: those open now)."""
        if len(self.diagnostics) >= budgets.MAX_DIAGNOSTICS:
            self.dropped_diagnostics += 1
            return
        chain = _chain_to(diagnostic.file, tuple(self.include_sites) if sites is None else sites)
        if chain and not diagnostic.included_from:
            diagnostic = diagnostic.with_chain(chain)
        self.diagnostics.append(diagnostic)

    def open_include(self, site: Site) -> None:
        """An ``include`` at ``site`` is being read and built (until ``close_include``)."""
        self.include_sites.append(site)

    def close_include(self) -> None:
        self.include_sites.pop()

    def _sorted_diagnostics(self) -> list[Diagnostic]:
        unique = [
            replace(d, message=_one_line(_cut(d.message))) for d in dict.fromkeys(self.diagnostics)
        ]

        def place(d: Diagnostic) -> tuple[bool, str, int, int, str, int, int]:
            first = d.origin
            return (
                first.file != self.file,
                first.file,
                first.line,
                first.col,
                d.file,
                d.line,
                d.col,
            )

        ordered = sorted(unique, key=place)
        if self.dropped_diagnostics:
            ordered.append(
                Diagnostic(
                    self.file,
                    1,
                    1,
                    f"{self.dropped_diagnostics} more problems not shown "
                    f"(budget MAX_DIAGNOSTICS: {budgets.MAX_DIAGNOSTICS})",
                )
            )
        return ordered

    def _check_keys(self, node: MapNode, allowed: tuple[str, ...], what: str) -> None:
        for key in node.keys():
            if key not in allowed:
                hint = did_you_mean(key, allowed)
                self.error(
                    node.key_node(key),
                    f"unknown key '{key}' in {what} ({hint}allowed: {', '.join(allowed)})",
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
        if len(node.value) > budgets.MAX_NAME_CHARS:
            self.error(
                node,
                f"mission name too long: more than {budgets.MAX_NAME_CHARS} "
                "characters (budget MAX_NAME_CHARS)",
            )
            return self.path.stem
        return node.value

    def _teleop(self, doc: MapNode) -> bool:
        node = doc.get("teleop_override")
        if node is None:
            return False
        if not isinstance(node, ScalarNode) or not isinstance(node.value, bool):
            self.error(node, "'teleop_override' must be true or false")
            return False
        return node.value

    def _triggers(self, doc: MapNode) -> list[dict[str, Any]]:
        node = doc.get("triggers")
        if node is None:
            return []
        if not isinstance(node, SeqNode):
            self.error(node, "'triggers' must be a list of mappings")
            return []
        for item in node:
            self._check_trigger(item)
        return [item.to_python() for item in node if isinstance(item, MapNode)]

    def _check_trigger(self, item: Node) -> None:
        """One ``triggers`` entry, as ``eva watch`` will read it; a problem is reported at
        its field where it names one."""
        try:
            trigger_of(item.to_python())
        except TriggerError as exc:
            site: Node | None = item
            spec = next(iter(item.items()))[1] if isinstance(item, MapNode) and item else None
            if exc.field is not None and isinstance(spec, MapNode) and exc.field in spec:
                known = exc.field in TRIGGER_KEYS  # a bad value, else an unknown field
                site = spec.get(exc.field) if known else spec.key_node(exc.field)
            self.error(site or item, f"trigger: {exc}")

    def load_unit(self, doc: MapNode, path: Path) -> Unit:
        """Parameters and subtrees of one file (the header checks; nodes come later)."""
        params = self.param_specs(doc.get("params"))
        subtrees: dict[str, MapNode] = {}
        node = doc.get("subtrees")
        if node is not None and not isinstance(node, MapNode):
            self.error(node, "'subtrees' must be a mapping of name: {params, root}")
        elif node is not None:
            for key, body in node.items():
                if not NAME_PATTERN.match(key):
                    self.error(node.key_node(key), f"subtree name '{key}' must be {IDENTIFIER}")
                if not isinstance(body, MapNode):
                    self.error(body, f"subtree '{key}' must be a mapping with 'root'")
                    continue
                self._check_keys(body, SUBTREE_KEYS, f"subtree '{key}'")
                if body.get("root") is None:
                    self.error(body, f"subtree '{key}' needs a 'root' node")
                    continue
                subtrees[key] = body
        return Unit(path, doc, params, subtrees)

    def param_specs(self, node: Node | None) -> dict[str, Param]:
        """``params:`` entries -> specs with defaults; problems go to the diagnostics.

        Read once per ``params:`` node: a subtree used many times shares its defaults."""
        if node is None:
            return {}
        known = self._specs.get(id(node))
        if known is None:
            known = (node, self._param_specs(node))
            self._specs[id(node)] = known
        return dict(known[1])

    def _param_specs(self, node: Node) -> dict[str, Param]:
        params: dict[str, Param] = {}
        if not isinstance(node, MapNode):
            self.error(node, "'params' must be a mapping of name: value")
            return params
        for key, value_node in node.items():
            if not NAME_PATTERN.match(key):
                self.error(node.key_node(key), f"parameter name '{key}' must be {IDENTIFIER}")
                continue
            if not self.writable(node.key_node(key), key, "parameter"):
                continue
            value = value_node.to_python()
            wrong = miskeyed(key, value)
            if wrong is not None:
                assert isinstance(value_node, MapNode)
                problems, value = wrong
                for misspelt, message in problems:
                    self.error(value_node.key_node(misspelt), message)
            if not is_typed(value):
                params[key] = Param(ParamSpec(key, None), value, value_node)
                continue
            spec, problem = typed_spec(key, value)
            if spec is None:
                self.error(value_node, problem or "bad parameter")
                continue
            default = REQUIRED if spec.required else value["default"]
            if default is not REQUIRED:
                problem = spec.check(default)
                if problem:
                    assert isinstance(value_node, MapNode)
                    site = value_node.get("default") or value_node  # or under a misspelt key
                    self.error(site, f"default of parameter {problem}")
            params[key] = Param(spec, default, value_node)
        return params

    def bind_params(
        self,
        params: dict[str, Param],
        with_node: Node | None,
        where: Node,
        overrides: dict[str, Any] | None = None,
        what: str = "the mission",
    ) -> dict[str, Any]:
        """Values for ``params``: defaults, then ``with:`` (caller's scope) or overrides."""
        values = {k: p.default for k, p in params.items()}
        if overrides is not None:
            for key, value in overrides.items():
                if key not in params:
                    known = ", ".join(params) or "none"
                    self.error(
                        None,
                        f"--param {key}: the mission has no parameter '{key}' "
                        f"(parameters: {known})",
                    )
                    continue
                problem = budgets.value_problem(value, self.sizes) or self.check(
                    params[key].spec, value
                )
                if problem:
                    self.error(None, f"--param {key}: {problem}")
                    continue
                values[key] = value
        if with_node is not None:
            if not isinstance(with_node, MapNode):
                self.error(with_node, "'with' must be a mapping of parameter: value")
            else:
                for key, node in with_node.items():
                    if key not in params:
                        known = ", ".join(params) or "none"
                        self.error(
                            with_node.key_node(key),
                            f"{what} has no parameter '{key}' (parameters: {known})",
                        )
                        continue
                    value = self.value(node)
                    if not self.has_ref(value):
                        problem = self.check(params[key].spec, value)
                        if problem:
                            self.error(node, problem)
                            values[key] = Placeholder(key)
                            continue
                    values[key] = value
        for key, value in values.items():
            if value is REQUIRED:
                how = "--param" if overrides is not None else "'with'"
                self.error(
                    where if overrides is None else params[key].node,
                    f"{what} needs parameter '{key}' (give it with {how})",
                )
                values[key] = Ref(key)
        return values

    # -- nodes -------------------------------------------------------------------------------------
    def unique_name(self, base: str) -> str:
        count = self._names.get(base, 0) + 1
        self._names[base] = count
        return base if count == 1 else f"{base}_{count}"

    def build(self, node: Node) -> py_trees.behaviour.Behaviour | None:
        """One node (with its modifiers), or None after reporting why it cannot be built."""
        if self._exhausted:
            return None
        self.nodes_built += 1
        if self.nodes_built > budgets.MAX_COMPILED_NODES:
            self._exhausted = True
            self.error(
                node,
                f"mission too large: more than {budgets.MAX_COMPILED_NODES} nodes "
                "with subtrees and includes expanded (budget MAX_COMPILED_NODES)",
            )
            return None
        self._depth += 1
        try:
            if self._depth > MAX_NODE_DEPTH:
                self.error(
                    node,
                    f"nodes nested too deeply (more than {MAX_NODE_DEPTH} levels; "
                    "budget MAX_NODE_DEPTH)",
                )
                return None
            return self._build(node)
        finally:
            self._depth -= 1

    def _report_type_keys(self, node: MapNode, kinds: list[str]) -> None:
        """A node without exactly one type key: a misspelt modifier is the likely cause."""
        for kind in kinds:
            hint = did_you_mean(kind, MODIFIERS, cutoff=0.75)
            if hint and len(kinds) > 1:
                self.error(
                    node.key_node(kind),
                    f"unknown modifier '{kind}'; {hint}(beside its type key a node takes only "
                    f"{', '.join(MODIFIERS)})",
                )
                return
        found = ", ".join(kinds) if kinds else "only " + ", ".join(node.keys())
        self.error(node, f"a node must have exactly one type key (found: {found})")

    def _build(self, node: Node) -> py_trees.behaviour.Behaviour | None:
        if not isinstance(node, MapNode) or len(node) == 0:
            self.error(
                node,
                "a node must be a mapping with exactly one key (its type), "
                "e.g. 'navigate: {goal: [1, 2]}'",
            )
            return None
        kinds = [k for k in node.keys() if k not in MODIFIERS]
        if len(kinds) != 1:
            self._report_type_keys(node, kinds)
            return None
        kind = kinds[0]
        body = node.get(kind)
        assert body is not None
        for modifier in ("with", "outputs"):
            key_node = node.key_node(modifier)
            if key_node is not None and kind not in ("use", "include"):
                self.error(key_node, f"'{modifier}' only goes with 'use' or 'include'")
        label = self._label(node)
        builder = self.plugins.nodes.get(kind)
        behaviour: py_trees.behaviour.Behaviour | None
        if builder is not None:
            name = "" if kind in ("use", "include") else self.unique_name(label or kind)
            self._with, self._outputs = node.get("with"), node.get("outputs")
            behaviour = builder(self, body, kind, name)
        else:
            manifest = self.registry.get(kind)
            if manifest is None:
                names = self.plugins.names()
                # The nearest name alone where there is one: the list is 44 names long.
                close = nearest(kind, names, cutoff=0.6)
                known = f"did you mean '{close}'?" if close else f"known: {', '.join(names)}"
                self.error(node.key_node(kind), f"unknown node '{kind}' ({known})")
                return None
            behaviour = self.build_skill(manifest, body, self.unique_name(label or kind))
        policy = node.get("on_failure")
        if policy is not None:
            behaviour = wrap_policy(self, policy, behaviour)
        return behaviour

    def _label(self, node: MapNode) -> str | None:
        label = node.get("name")
        if label is None:
            return None
        if (
            not isinstance(label, ScalarNode)
            or not isinstance(label.value, str)
            or not NAME_PATTERN.match(label.value)
        ):
            self.error(label, f"'name' must be {IDENTIFIER}")
            return None
        # A subtree used twice, or a file included twice, names its nodes twice from the
        # same place (renamed name_2 in the tree); two places of one file naming two
        # nodes alike is a slip that makes the journal's events ambiguous to its reader.
        first = self._labels.setdefault(label.value, label)
        if first.file == label.file and (first.line, first.col) != (label.line, label.col):
            self.error(
                label,
                f"name '{label.value}' is already given to the node at line {first.line}: "
                "names tell nodes apart in the journal and the report",
            )
        return label.value

    def writable(self, where: Node | None, name: str, what: str) -> bool:
        """False (and an error) when a mission would write the reserved ``name``, or (for
        a variable) a parameter of the scope: parameters are substituted as the mission
        compiles, so the variable would never be read."""
        if name in RESERVED_NAMES:
            self.error(
                where,
                f"{what} '{name}' is a reserved name: missions may read it but not "
                f"write it (reserved: {', '.join(sorted(RESERVED_NAMES))})",
            )
            return False
        if what != "parameter" and name in self.params:
            self.error(
                where,
                f"{what} '{name}' has the name of a parameter, which is fixed when the "
                f"mission compiles: '${name}' would still mean the parameter; give the "
                "variable its own name",
            )
            return False
        return True

    def spend(self, kind: str, where: Node) -> bool:
        """Count one ``use`` or ``include`` expansion; False (and an error) past its budget."""
        limits = {
            "use": ("MAX_SUBTREE_EXPANSIONS", budgets.MAX_SUBTREE_EXPANSIONS),
            "include": ("MAX_INCLUDE_EXPANSIONS", budgets.MAX_INCLUDE_EXPANSIONS),
        }
        name, limit = limits[kind]
        self.expansions[kind] += 1
        if self.expansions[kind] == limit + 1:
            self._exhausted = True
            self.error(where, f"too many '{kind}' expansions: more than {limit} (budget {name})")
        return self.expansions[kind] <= limit

    def take_with(self) -> Node | None:
        """The ``with:`` of the node being built (for ``use`` / ``include``)."""
        node, self._with = getattr(self, "_with", None), None
        return node

    def take_outputs(self) -> Node | None:
        """The ``outputs:`` of the node being built (for ``use`` / ``include``)."""
        node, self._outputs = getattr(self, "_outputs", None), None
        return node

    # -- variables and subtree scopes ------------------------------------------------------------
    def define(self, name: str) -> None:
        """``name`` is written here: in the innermost subtree's own scope, or the mission's."""
        if self.scopes:
            self.scopes[-1].defined.add(name)
            self.scoped_names.setdefault(name, self.scopes[-1].subtree)
        else:
            self.known_vars.add(name)

    def _read(self, entry: Read) -> None:
        (self.scopes[-1].reads if self.scopes else self.names_to_check).append(entry)

    def open_scope(self, subtree: str) -> Scope:
        scope = Scope(subtree)
        self.scopes.append(scope)
        return scope

    def close_scope(self, scope: Scope) -> None:
        """Check what the subtree read: its own variables and shared names only."""
        self.scopes.pop()
        for node, name, how, sites in scope.reads:
            if name in scope.defined or name in self.known_vars_everywhere:
                continue
            self._scope_reported.add((id(node), name))
            what = f"'${name}'" if how == "ref" else f"name '{name}' in expression"
            message = (
                f"{what} is not visible in subtree '{scope.subtree}': a subtree sees "
                f"its parameters, the robot's state and what it writes itself (pass "
                f"it in: with: {{param: ${name}}})"
            )
            diagnostic = node.diagnostic(message) if how == "ref" else _at_name(node, name, message)
            self.add_diagnostic(diagnostic, sites)

    def build_scoped(
        self,
        unit: Unit,
        name: str,
        params: dict[str, Any],
        root: Node,
        declared: list[str],
        subtree: MapNode,
    ) -> py_trees.behaviour.Behaviour | None:
        """Build a subtree's root in a scope of its own and check what it reads and writes."""
        scope = self.open_scope(name)
        try:
            built = self.build_in(unit, params, root)
        finally:
            self.close_scope(scope)
        outputs_node = subtree.get("outputs")
        for output in declared:
            if output not in scope.defined:
                self.error(
                    outputs_node, f"subtree '{name}' declares output '{output}' but never writes it"
                )
        return built

    def declared_outputs(self, subtree: MapNode, name: str) -> list[str]:
        """``outputs: [var, ...]`` of a subtree: the variables it writes back to its caller."""
        node = subtree.get("outputs")
        if node is None:
            return []
        if not isinstance(node, SeqNode):
            self.error(node, f"subtree '{name}' outputs must be a list of variable names")
            return []
        names: list[str] = []
        for item in node:
            value = item.value if isinstance(item, ScalarNode) else None
            if not isinstance(value, str) or not NAME_PATTERN.match(value):
                self.error(item, f"subtree '{name}' output must be a variable name")
            elif value in names:
                self.error(item, f"subtree '{name}' output '{value}' is listed twice")
            elif self.writable(item, value, "output"):
                names.append(value)
        return names

    @property
    def known_vars_everywhere(self) -> frozenset[str]:
        """Names every scope may read: the robot's state and the failure bookkeeping."""
        return BUILTIN_NAMES | RESERVED_NAMES

    def build_skill(
        self, manifest: Manifest, body: Node, name: str
    ) -> py_trees.behaviour.Behaviour | None:
        if isinstance(body, ScalarNode) and body.value is None:
            body = MapNode(body.file, body.line, body.col, ())
        if not isinstance(body, MapNode):
            self.error(body, f"arguments of '{manifest.name}' must be a mapping")
            return None
        args: dict[str, Any] = {}
        ok = True
        for key, value_node in body.items():
            arg = manifest.arg(key)
            if arg is None:
                known = ", ".join(a.name for a in manifest.args) or "none"
                where = (
                    f"; '{key}' is a modifier: it goes beside '{manifest.name}', at the "
                    "same indentation, not among its arguments"
                    if key in MODIFIERS
                    else ""
                )
                self.error(
                    body.key_node(key),
                    f"'{manifest.name}' has no argument '{key}' (arguments: {known}){where}",
                )
                ok = False
                continue
            value = self.value(value_node)
            if not self.has_ref(value):
                problem = self.check(arg, value) or self._check_goals(arg, value)
                if problem:
                    self.error(value_node, problem)
                    ok = False
                    continue
            if key == "output" and isinstance(value, str) and value:
                if not self.writable(value_node, value, "output"):
                    ok = False
                    continue
                self.define(value)
            args[key] = value
        for arg in manifest.args:
            if arg.required and arg.name not in args and body.get(arg.name) is None:
                self.error(
                    body, f"'{manifest.name}' needs argument '{arg.name}' ({arg.doc or arg.type})"
                )
                ok = False
        if ok and not self._cross_check(manifest, body, args):
            ok = False
        if not ok:
            return None
        assert manifest.factory is not None
        leaf: py_trees.behaviour.Behaviour = manifest.factory(name, args)
        return leaf

    def _check_goals(self, arg: Arg, value: Any) -> str | None:
        """With a world (``eva validate --world``): why a literal pose or route point cannot
        be a goal on its map (off the map, in a wall, in unknown space), else None."""
        if self.goal_check is None or value is None or arg.type not in ("pose", "route"):
            return None
        if arg.type == "pose":
            problem = self.goal_check(value)
            return f"'{arg.name}': {problem}" if problem else None
        # Every bad checkpoint at once: a route drawn on the wrong map has several.
        problems = [
            f"checkpoint {index}: {problem}"
            for index, point in enumerate(value)
            if (problem := self.goal_check(point))
        ]
        return f"'{arg.name}' {'; '.join(problems)}" if problems else None

    def _cross_check(self, manifest: Manifest, body: MapNode, args: dict[str, Any]) -> bool:
        """The skill's own check of its arguments together (``check_args``), if it has one.

        Only literal arguments take part (one holding a ``$ref`` is checked at run time).
        """
        check = getattr(manifest.factory, "check_args", None)
        if check is None:
            return True
        values = {a.name: a.default for a in manifest.args if not a.required}
        values.update(args)
        if any(self.has_ref(v) for v in values.values()):
            return True
        problem = check(values)
        if problem is None:
            return True
        where = body.get(problem[0])
        self.error(where if where is not None else body, problem[1])
        return False

    # -- values, names and expressions ----------------------------------------------------------
    def value(self, node: Node) -> Any:
        """Plain data with ``$name`` parameters substituted and other ``$name`` as Refs.

        Parameters are shared, not copied: a value built of them is measured against the
        value budgets as it would be written out (a Placeholder and an error past them).
        """
        if isinstance(node, ScalarNode):
            if isinstance(node.value, str) and node.value.startswith("$"):
                return self._reference(node)
            return node.value
        literal = self._literal.get(id(node))
        if literal is not None and literal[1]:
            return literal[2]  # no $ inside: the same value wherever it is expanded
        built: Any
        if isinstance(node, SeqNode):
            built = [self.value(item) for item in node]
        elif isinstance(node, MapNode):
            built = {key: self.value(value) for key, value in node.items()}
        else:
            return node.to_python()
        problem = budgets.value_problem(built, self.sizes)
        if problem:
            self.error(node, problem)
            return Placeholder("too_large")
        pure = all(
            self._literal.get(id(child), (None, True))[1] and not _is_dollar(child)
            for child in _child_nodes(node)
        )
        self._literal[id(node)] = (node, pure, built)
        return built

    def has_ref(self, value: Any) -> bool:
        """``contains_ref(value)``, once per distinct container."""
        return self._flag(value, "ref", contains_ref)

    def has_placeholder(self, value: Any) -> bool:
        """``contains_placeholder(value)``, once per distinct container."""
        return self._flag(value, "placeholder", contains_placeholder)

    def _flag(self, value: Any, kind: str, test: Callable[[Any], bool]) -> bool:
        if not isinstance(value, (list, dict)):
            return test(value)
        known = self._flags.get((id(value), kind))
        if known is None:
            known = (value, test(value))
            self._flags[(id(value), kind)] = known
        return known[1]

    def check(self, arg: Arg | ParamSpec, value: Any) -> str | None:
        """Why ``value`` does not fit ``arg`` (a skill argument or a parameter's spec), or
        None; each (argument, container) pair is checked once."""

        def run() -> str | None:
            return arg.check(value) if isinstance(arg, ParamSpec) else check_value(arg, value)

        if not isinstance(value, (list, dict)):
            return run()
        key = (id(arg), id(value))
        known = self._checks.get(key)
        if known is None:
            known = (arg, value, run())
            self._checks[key] = known
        return known[2]

    def _reference(self, node: ScalarNode) -> Any:
        assert isinstance(node.value, str)
        ref = parse_ref(node.value)
        if ref is None:
            self.error(node, f"'{node.value}' is not a valid reference ($name or $name.field)")
            return None
        if ref.name not in self.params:
            self._read((node, ref.name, "ref", tuple(self.include_sites)))
            return ref
        value = self.params[ref.name]
        if isinstance(value, Placeholder):
            return value
        if isinstance(value, Ref):  # a subtree parameter bound to a blackboard variable
            return Ref(value.name, value.path + ref.path)
        if not ref.path:
            return value
        try:
            return ref.lookup(self.params)
        except ResolveError as exc:
            self.error(node, str(exc))
            return None

    @overload
    def expression(
        self, node: Node, what: str, template: Literal[False] = False
    ) -> tuple[Expression | None, dict[str, Any]]: ...

    @overload
    def expression(
        self, node: Node, what: str, template: Literal[True]
    ) -> tuple[Template | None, dict[str, Any]]: ...

    def expression(
        self, node: Node, what: str, template: bool = False
    ) -> tuple[Expression | Template | None, dict[str, Any]]:
        """Parse an expression (or template) scalar; its parameter names become bindings."""
        if not isinstance(node, ScalarNode) or node.value is None:
            self.error(node, f"{what} must be {'text' if template else 'an expression'}")
            return None, {}
        source = node.text if not isinstance(node.value, str) else node.value
        try:
            parsed: Expression | Template = (
                parse_template(source) if template else parse_expression(source)
            )
        except ExpressionError as exc:
            col = node.col + (0 if node.plain else 1) + max((exc.column or 1) - 1, 0)
            self.add_diagnostic(Diagnostic(node.file, node.line, col, f"{what}: {exc.message}"))
            return None, {}
        bindings: dict[str, Any] = {}
        for name in sorted(parsed.names):
            if name in self.params:
                bindings[name] = self.params[name]
            else:
                self._read((node, name, "expr", tuple(self.include_sites)))
        return parsed, bindings

    def condition(
        self, node: Node, what: str, fixed: str
    ) -> tuple[Expression | None, dict[str, Any]]:
        """:meth:`expression` for a condition (``check``, a guard's ``when``), refused when
        it reads no name at all: ``check: 5`` is true on every tick, which is never what
        a writer meant (``fixed`` says what to write for a fixed outcome)."""
        expression, bindings = self.expression(node, what)
        if expression is None or expression.names:
            return expression, bindings
        try:
            value = "true" if expression.evaluate({}) else "false"
        except ExpressionError:
            value = "an error"
        self.error(
            node,
            f"{what} '{expression.source.strip()}' reads no variable or parameter, so it is "
            f"always {value}: {fixed}",
        )
        return None, {}

    def _check_names(self) -> None:
        for node, name, how, sites in self.names_to_check:
            if name in self.known_vars or (id(node), name) in self._scope_reported:
                continue
            inside = self.scoped_names.get(name)
            if inside is not None:
                message = (
                    f"'{name}' is written only inside subtree '{inside}', whose "
                    f"variables are its own: declare it in the subtree's outputs"
                )
                self.add_diagnostic(
                    node.diagnostic(message) if how == "ref" else _at_name(node, name, message),
                    sites,
                )
            elif how == "ref":
                message = (
                    f"'${name}' is not defined (not a parameter, subtree parameter, "
                    "for_each variable, skill output or set variable)"
                )
                self.add_diagnostic(node.diagnostic(message), sites)
            else:
                message = (
                    f"unknown name '{name}' in expression (not a parameter, "
                    "for_each variable, skill output, set variable or built-in)"
                )
                self.add_diagnostic(_at_name(node, name, message), sites)

    # -- subtrees and includes -------------------------------------------------------------------
    def build_in(
        self, unit: Unit, params: dict[str, Any], node: Node
    ) -> py_trees.behaviour.Behaviour | None:
        """Build ``node`` with ``unit``'s subtrees and ``params`` as the parameter scope."""
        saved = (self.unit, self.params)
        self.unit, self.params = unit, params
        try:
            return self.build(node)
        finally:
            self.unit, self.params = saved

    def _check_unused_subtrees(self, unit: Unit) -> None:
        """Subtrees never used are still checked, with their defaults."""
        for name, body in unit.subtrees.items():
            if (unit.resolved, name) in self.used_subtrees:
                continue
            specs = self.param_specs(body.get("params"))
            values = {
                k: (Placeholder(k) if p.default is REQUIRED else p.default)
                for k, p in specs.items()
            }
            root = body.get("root")
            assert root is not None
            self.subtree_stack.append((unit.resolved, name))
            declared = self.declared_outputs(body, name)
            self.build_scoped(unit, name, {**unit.bound, **values}, root, declared, body)
            self.subtree_stack.pop()


def _child_nodes(node: Node) -> tuple[Node, ...]:
    if isinstance(node, SeqNode):
        return node.items
    if isinstance(node, MapNode):
        return tuple(value for _, value in node.pairs)
    return ()


def _is_dollar(node: Node) -> bool:
    return (
        isinstance(node, ScalarNode) and isinstance(node.value, str) and node.value.startswith("$")
    )


def _cut(message: str) -> str:
    limit = budgets.MAX_MESSAGE_CHARS
    return message if len(message) <= limit else message[: limit - 3] + "..."


def _chain_to(file: str, sites: tuple[Site, ...]) -> tuple[Site, ...]:
    """The includes that lead into ``file``: ``sites[j]`` is in the j-th file of the open
    chain (the first in the file the user named), so a problem in a file that holds
    ``sites[j]`` is reached through ``sites[:j]``, and one in none of them (the innermost
    included file) through all of them."""
    for j, site in enumerate(sites):
        if site.file == file:
            return sites[:j]
    return sites


def _library_env() -> list[Path]:
    import os

    return [Path(p) for p in os.environ.get(LIBRARY_ENV, "").split(os.pathsep) if p]


def _one_line(message: str) -> str:
    """Messages quote user text: keep them on one line whatever that text holds."""
    return message.replace("\r", "\\r").replace("\n", "\\n").replace("\t", "\\t")


def contains_placeholder(value: Any) -> bool:
    """A Placeholder anywhere in ``value`` (each shared part looked at once)."""
    return reaches(value, lambda v: isinstance(v, Placeholder))


def contains_ref(value: Any) -> bool:
    """A Ref anywhere in ``value`` (each shared part looked at once)."""
    return reaches(value, lambda v: isinstance(v, Ref))


def _at_name(node: Node, name: str, message: str) -> Diagnostic:
    """A diagnostic at ``name``'s first place in a one-line expression scalar (at the
    scalar's start when the place is unknown: a block scalar, a name inside a string)."""
    source = node.value if isinstance(node, ScalarNode) else None
    col = node.col
    if isinstance(source, str) and "\n" not in source:
        match = re.search(rf"(?<![\w.$'\"]){re.escape(name)}(?!\w)", source)
        if match is not None:
            quoted = isinstance(node, ScalarNode) and not node.plain
            col = node.col + (1 if quoted else 0) + match.start()
    return Diagnostic(node.file, node.line, col, message)


def compile_mission(
    path: str | Path,
    params: dict[str, Any] | None = None,
    library: list[Path] | None = None,
    goal_check: Callable[[Any], str | None] | None = None,
    registry: Registry | None = None,
) -> CompiledMission:
    """Compile a mission file; raises MissionError with every problem found (never others).

    ``library``: folders ``include`` may read besides the mission's own folder (default:
    the ``EVA_MISSION_LIBRARY`` environment variable). ``goal_check``: why a literal
    goal point cannot be reached on a known map, or None (``eva validate --world``).
    ``registry``: the skills and node types allowed (default: those installed).
    """
    try:
        compiler = Compiler(path, params, library, registry=registry)
        compiler.goal_check = goal_check
        return compiler.compile()
    except RecursionError:
        raise MissionError.at(str(path), 1, 1, "mission nested too deeply") from None
    except MemoryError:
        raise MissionError.at(str(path), 1, 1, "mission too large to compile") from None


def compile_document(
    document: dict[str, Any] | str,
    origin_name: str,
    params: dict[str, Any] | None = None,
    library: list[Path] | None = None,
    registry: Registry | None = None,
) -> CompiledMission:
    """Compile a mission built in memory: a mapping (as a mission file would load) or its
    YAML text. It goes through the same loader, validator and budgets as a file; the
    diagnostics name ``origin_name`` (e.g. ``isar:<mission id>``). Raises MissionError."""
    if isinstance(document, str):
        text = document
    else:
        try:
            text = yaml.safe_dump(document, sort_keys=False, default_flow_style=False)
        except yaml.YAMLError as exc:
            raise MissionError.at(origin_name, 1, 1, f"not a mission document ({exc})") from None
    if len(text.encode("utf-8", "surrogatepass")) > MAX_FILE_BYTES:
        raise MissionError.at(origin_name, 1, 1, FILE_TOO_LARGE)
    try:
        return Compiler(origin_name, params, library, text=text, registry=registry).compile()
    except RecursionError:
        raise MissionError.at(origin_name, 1, 1, "mission nested too deeply") from None
    except MemoryError:
        raise MissionError.at(origin_name, 1, 1, "mission too large to compile") from None
