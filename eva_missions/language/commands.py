"""Command-line front ends of the language (the CLI wires them): validate, show, skills, schema.

Errors are printed one per line as ``FILE:LINE:COL: message`` on stderr and give exit
status 2; success is 0. Nothing here raises for a bad mission file.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import py_trees

from eva_missions.language.compiler import CompiledMission, compile_mission
from eva_missions.language.errors import MissionError, printable

EXIT_BAD_INPUT = 2


def _compile(
    file: str | Path, params: dict[str, Any] | None = None, goal_check: GoalCheck | None = None
) -> CompiledMission | None:
    try:
        return compile_mission(file, params, goal_check=goal_check)
    except MissionError as exc:
        for diagnostic in exc.diagnostics:
            print(diagnostic, file=sys.stderr)
        return None


GoalCheck = Callable[[Any], "str | None"]


def world_goal_check(world: str | Path) -> GoalCheck:
    """Why a point cannot be a navigation goal on ``world``'s map (the simulator's own
    check: off the map, in a wall, in unknown space, too close to a wall), else None.

    Only the map is used, as the robot knows it: obstacles of the world file are not.
    Raises ``ValueError`` with a one-line message for a world that cannot be loaded.
    """
    from eva_missions.robot import WAFFLE_PI
    from sim_backend.costmap import Costmap
    from sim_backend.navigation import NavParams
    from sim_backend.planner import check_goal
    from sim_backend.world import load_world

    loaded = load_world(world)
    nav = NavParams()
    costmap = Costmap(loaded.grid, WAFFLE_PI, nav.inflation_radius, nav.cost_scaling)

    def check(point: Any) -> str | None:
        if not isinstance(point, (list, tuple)) or len(point) not in (2, 3):
            return None  # the type check reports shapes
        yaw = float(point[2]) if len(point) == 3 else None
        problem = check_goal(costmap, (float(point[0]), float(point[1])), yaw)
        return None if problem is None else getattr(problem, "message", "") or str(problem)

    return check


def validate_command(
    files: Iterable[str | Path],
    params: dict[str, Any] | None = None,
    world: str | Path | None = None,
) -> int:
    """Compile every file; print ``FILE: ok (N nodes)`` or its errors. 2 if any failed.

    ``params``: ``--param`` values (a mission's required parameters can then be checked);
    ``world``: goals and route points written in the mission are checked against its map.
    """
    goal_check = None
    if world is not None:
        try:
            goal_check = world_goal_check(world)
        except (ValueError, OSError) as exc:
            print(printable(f"eva validate: --world {world}: {exc}"), file=sys.stderr)
            return EXIT_BAD_INPUT
    status = 0
    for file in files:
        compiled = _compile(file, params, goal_check)
        if compiled is None:
            status = EXIT_BAD_INPUT
            continue
        if compiled.library:
            print(printable(f"{file}: ok (a library of subtrees: include it from a mission)"))
            continue
        count = sum(1 for _ in compiled.root.iterate())
        print(printable(f"{file}: ok ({count} nodes)"))
    return status


def show_command(file: str | Path, dot: bool = False, params: dict[str, Any] | None = None) -> int:
    """Print the compiled tree (py_trees unicode tree), or Graphviz DOT text."""
    compiled = _compile(file, params)
    if compiled is None:
        return EXIT_BAD_INPUT
    text = dot_text(compiled.root) if dot else tree_text(compiled.root)
    print("\n".join(printable(line) for line in text.splitlines()))
    return 0


_SHAPES = {
    "Sequence": "box",
    "Selector": "octagon",
    "Parallel": "parallelogram",
    "StateMachine": "doubleoctagon",
}


def node_notes(node: py_trees.behaviour.Behaviour) -> list[str]:
    """What the tree's shape alone does not show: a subtree's origin, a state machine's
    initial state, a guard's condition. (State names label the machine's children.)"""
    from eva_missions.nodes.guards import Guarded
    from eva_missions.nodes.state_machine import StateMachine

    notes = []
    origin = getattr(node, "origin", None)
    if origin:
        notes.append(str(origin))
    if isinstance(node, StateMachine):
        notes.append(f"initial {node.initial}")
    if isinstance(node, Guarded):
        notes.append(f"{len(node.guards)} guards")
    return notes


def child_labels(node: py_trees.behaviour.Behaviour) -> dict[int, str]:
    """Labels of the edges to a node's children: ``state S: outcome -> T, ...`` for a state
    machine, ``mission`` / ``guard N when EXPR`` for the guards' wrapper."""
    from eva_missions.nodes.guards import Guarded
    from eva_missions.nodes.state_machine import StateMachine

    labels: dict[int, str] = {}
    if isinstance(node, StateMachine):
        for state, child in node.states.items():
            moves = ", ".join(f"{o} -> {t}" for o, t in node.transitions.get(state, {}).items())
            labels[id(child)] = f"state {state}" + (f" ({moves})" if moves else "")
    elif isinstance(node, Guarded):
        labels[id(node.root)] = "mission"
        for index, guard in enumerate(node.guards):
            labels[id(guard.node)] = f"guard {index} when {guard.when.source}"
    return labels


def tree_text(root: py_trees.behaviour.Behaviour) -> str:
    """The compiled tree as indented text: ``name (Type)  [notes]`` per node, a state's
    name and transitions and a guard's condition before the node they label."""
    lines: list[str] = []
    stack: list[tuple[py_trees.behaviour.Behaviour, str, str, str]] = [(root, "", "", "")]
    while stack:
        node, lead, branch, label = stack.pop()
        notes = node_notes(node)
        text = f"{label}: " if label else ""
        text += f"{node.name} ({type(node).__name__})"
        if notes:
            text += "  [" + "; ".join(notes) + "]"
        lines.append(lead + branch + text)
        labels = child_labels(node)
        children = list(node.children)
        inner = lead + ("" if not branch else ("    " if branch == "└── " else "│   "))
        for index in range(len(children) - 1, -1, -1):
            child = children[index]
            mark = "└── " if index == len(children) - 1 else "├── "
            stack.append((child, inner, mark, labels.get(id(child), "")))
    return "\n".join(lines)


def dot_text(root: py_trees.behaviour.Behaviour) -> str:
    """The tree as Graphviz DOT (no pydot needed): one node per behaviour, parent -> child."""
    lines = ["digraph mission {", '  node [fontname="Helvetica" fontsize=10];']
    ids: dict[int, str] = {}
    for index, node in enumerate(root.iterate()):
        ids[id(node)] = f"n{index}"
    for node in root.iterate():
        kind = type(node).__name__
        shape = _SHAPES.get(kind, "ellipse" if not node.children else "component")
        notes = "".join(f"\\n[{n}]" for n in node_notes(node))
        label = f"{node.name}\\n({kind}){notes}".replace('"', '\\"')
        lines.append(f'  {ids[id(node)]} [label="{label}" shape={shape}];')
    for node in root.iterate():
        labels = child_labels(node)
        for child in node.children:
            edge = labels.get(id(child))
            escaped = (edge or "").replace("\\", "\\\\").replace('"', '\\"')
            attrs = f' [label="{escaped}"]' if edge else ""
            lines.append(f"  {ids[id(node)]} -> {ids[id(child)]}{attrs};")
    lines.append("}")
    return "\n".join(lines)


def skills_command() -> int:
    """Print every skill manifest as a rich table."""
    from rich.console import Console
    from rich.table import Table

    from eva_missions.registry import skill_registry

    table = Table(title="Skills", show_lines=True)
    table.add_column("skill", no_wrap=True)  # a name cut short cannot be typed
    for column in ("arguments", "outputs", "failure reasons", "doc"):
        table.add_column(column)
    for name, manifest in sorted(skill_registry().items()):
        args = []
        for arg in manifest.args:
            text = f"{arg.name}: {arg.type}"
            if arg.choices:
                text += f" ({'|'.join(arg.choices)})"
            if arg.unit:
                text += f" [{arg.unit}]"
            if arg.min is not None or arg.max is not None:
                low = "" if arg.min is None else f"{arg.min:g}"
                high = "" if arg.max is None else f"{arg.max:g}"
                text += f" {low}..{high}"
            text += " required" if arg.required else f" = {arg.default!r}"
            args.append(text)
        table.add_row(
            name,
            "\n".join(args),
            ", ".join(manifest.outputs),
            ", ".join(manifest.failure_reasons),
            manifest.doc,
        )
    Console().print(table)
    return 0


def schema_command() -> int:
    """Print the mission language's JSON Schema."""
    from eva_missions.language.schema import mission_schema

    print(json.dumps(mission_schema(), indent=2))
    return 0
