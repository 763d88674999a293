"""The defences of docs/security.md one by one, in process: budgets, escaping, safe file
names, run-time argument checks, and the executive's last line (internal_error)."""

from __future__ import annotations

import re
import time
from pathlib import Path
from typing import Any

import py_trees
import pytest
from node_doubles import Runner, compile_text
from py_trees.common import Status

from eva_missions import protocol
from eva_missions.cli import UsageError, parse_param
from eva_missions.context import MissionContext
from eva_missions.executive import FAILURE, Executive
from eva_missions.language import budgets
from eva_missions.language.budgets import BudgetExceeded, SizeMemo, value_problem
from eva_missions.language.compiler import CompiledMission, Mission, contains_ref
from eva_missions.language.errors import Diagnostic, printable
from eva_missions.language.expressions import ExpressionError, parse_expression, parse_template
from eva_missions.language.values import Ref, ResolveError, resolve
from eva_missions.report.paths import UnsafePath, report_path, safe_stem


def _doubled(levels: int) -> list[Any]:
    value: list[Any] = [1]
    for _ in range(levels):
        value = [value, value]
    return value


# -- escaping ----------------------------------------------------------------------------------


def test_printable_escapes_every_control_character() -> None:
    text = "ok\x1b[2J\x1b]0;title\x07\r\n\t\x9b\u202e\\x"
    assert printable(text) == "ok\\x1b[2J\\x1b]0;title\\x07\\r\\n\\t\\x9b\\u202e\\x"
    assert printable("plain: é ü 日本") == "plain: é ü 日本"


def test_diagnostics_are_printed_escaped() -> None:
    line = str(Diagnostic("m\x1b.yaml", 3, 4, "unknown node '\x1b[1A'"))
    assert line == "m\\x1b.yaml:3:4: unknown node '\\x1b[1A'"


# -- file names from mission values ------------------------------------------------------------


@pytest.mark.parametrize(
    "ident", ["../../../x", "/etc/passwd", "a\0b", "..", ".hidden", "", "x" * 500, "a/b"]
)
def test_safe_stem_is_one_plain_name(ident: str) -> None:
    stem = safe_stem(ident)
    assert stem and len(stem) <= 64 and not stem.startswith(".")
    assert all(c.isalnum() or c in "_.-" for c in stem)


def test_safe_stem_keeps_plain_ids_and_separates_cleaned_ones() -> None:
    assert safe_stem("box_1") == "box_1"
    assert safe_stem("a/b") != safe_stem("a_b") and safe_stem("a/b") != safe_stem("a?b")


def test_report_path_refuses_to_leave_the_report(tmp_path: Path) -> None:
    assert report_path(tmp_path, "photos/a.png") == tmp_path.resolve() / "photos" / "a.png"
    for bad in ("../x.png", "photos/../../x.png", "/etc/passwd", "."):
        with pytest.raises(UnsafePath):
            report_path(tmp_path, bad)
    (tmp_path / "photos").symlink_to("/tmp")
    with pytest.raises(UnsafePath):
        report_path(tmp_path, "photos/a.png")


# -- value budgets -----------------------------------------------------------------------------


def test_shared_values_are_measured_once_per_part() -> None:
    value = _doubled(60)  # 3 * 2**60 - 1 elements written out, 61 lists in memory
    started = time.perf_counter()
    size = SizeMemo().measure(value)
    assert size.elements == 3 * 2**60 - 1 and size.depth == 61
    assert contains_ref(value) is False and contains_ref([value, Ref("x")]) is True
    assert time.perf_counter() - started < 0.5
    assert "budget MAX_VALUE_ELEMENTS" in (value_problem(value) or "")
    assert value_problem(_doubled(10)) is None


def test_depth_and_bytes_budgets() -> None:
    deep: list[Any] = []
    for _ in range(budgets.MAX_VALUE_DEPTH + 1):
        deep = [deep]
    assert "budget MAX_VALUE_DEPTH" in (value_problem(deep) or "")
    wide = ["x" * 1000] * (budgets.MAX_VALUE_BYTES // 1000 + 1)
    assert "budget MAX_VALUE_BYTES" in (value_problem(wide) or "")


def test_resolve_refuses_a_value_past_the_budget() -> None:
    scope = {"a": _doubled(15)}  # 2**16 - 1 elements: within budget alone
    assert resolve(Ref("a"), scope) is scope["a"]  # a plain reference is shared, not copied
    with pytest.raises(ResolveError, match="budget MAX_VALUE_ELEMENTS"):
        resolve([Ref("a"), Ref("a")], scope)


# -- expressions -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("source", "budget"),
    [
        ("'a' * 6000 + 'a' * 6000", "MAX_STRING_CHARS"),
        ("['a' * 6000, 'a' * 6000]", "MAX_SEQUENCE_ITEMS"),
        ("(s, s, s)", "MAX_SEQUENCE_ITEMS"),
        ("[1] * 9000 + [1] * 9000", "MAX_SEQUENCE_ITEMS"),
    ],
)
def test_expressions_cannot_build_large_values(source: str, budget: str) -> None:
    with pytest.raises(ExpressionError, match=budget):
        parse_expression(source).evaluate({"s": "x" * 4000})


def test_rendered_template_is_bounded() -> None:
    template = parse_template("{s}{s}{s}")
    assert len(template.render({"s": "x" * 3000})) == 9000
    with pytest.raises(ExpressionError, match="budget MAX_STRING_CHARS"):
        template.render({"s": "x" * 4000})


# -- journal budget, reserved names in the scope ---------------------------------------------


def test_journal_budget_raises_once_then_keeps_closing_events(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setattr("eva_missions.context.MAX_JOURNAL_BYTES", 2000)
    ctx = MissionContext()
    ctx.open_journal(tmp_path / "events.jsonl")
    ctx.record("log", "n", message="x" * 900)
    ctx.record("log", "n", message="x" * 900)
    with pytest.raises(BudgetExceeded, match="budget MAX_JOURNAL_BYTES"):
        ctx.record("log", "n", message="x" * 900)
    ctx.record("log", "n", message="dropped")
    ctx.record("mission_end", "m", status="FAILURE", reason="budget_exceeded")
    ctx.close_journal()
    assert [e["type"] for e in ctx.events] == ["log", "log", "mission_end"]
    assert ctx.dropped_events == 2
    assert (tmp_path / "events.jsonl").read_text().count("\n") == 3


def test_mission_values_cannot_hide_comms_age() -> None:
    ctx = MissionContext(params={"comms_age": 0})
    ctx.blackboard["comms_age"] = 0
    ctx.blackboard["battery"] = 1.0
    ctx.operator_seen = -100.0
    scope = ctx.scope()
    assert scope["comms_age"] == 100.0 and scope["battery"] == 1.0


# -- --param -------------------------------------------------------------------------------------


def test_param_values_use_the_bounded_loader() -> None:
    assert parse_param("goal=[1.0, -2.3, 0]") == ("goal", [1.0, -2.3, 0])
    bomb = "[" + ", ".join(["&a0 [1]"] + [f"&a{i} [*a{i - 1}, *a{i - 1}]" for i in range(1, 40)])
    started = time.perf_counter()
    with pytest.raises(UsageError, match="alias expansion"):
        parse_param(f"p={bomb}]")
    with pytest.raises(UsageError, match="tags are not allowed"):
        parse_param("p=!!python/object:os.system ls")
    assert time.perf_counter() - started < 2.0


# -- run-time argument checks --------------------------------------------------------------------


@pytest.mark.parametrize(
    ("value", "node"),
    [
        ("{id: a}", "photograph: {target: $v}"),
        ("[1, a]", "navigate: {goal: $v}"),
        ("5", "follow_route: {waypoints: $v}"),
        ("comms_age", "ask_operator: {question: q, timeout: 0, output: $v}"),
    ],
)
def test_refs_are_checked_against_the_manifest(tmp_path: Path, value: str, node: str) -> None:
    compiled = compile_text(
        tmp_path, f"mission: m\nroot:\n  sequence:\n    - set: {{v: {value}}}\n    - {node}\n"
    )
    runner = Runner(compiled)
    assert runner.run(20) == Status.FAILURE
    failure = runner.ctx.blackboard["last_failure"]
    assert failure["reason"] == "invalid_argument" and "resolved at run time" in failure["detail"]


# -- the executive's last line -------------------------------------------------------------------


class _Backend:
    """What the executive reads of a backend, with two running goals (one is ours)."""

    _session_tag = "abcd1234"
    goals_sent = 2

    def __init__(self) -> None:
        self.time = 0.0
        self.pose = (0.0, 0.0, 0.0)
        self.cancelled: list[str] = []
        running = {"action": "navigate", "status": protocol.EXECUTING}
        self.snapshot: dict[str, Any] = {
            "goals": {"navigate-abcd1234-1": dict(running), "navigate-other-1": dict(running)}
        }

    def advance(self, dt: float) -> None:
        self.time += dt

    def cancel_goal(self, action: str, goal_id: str) -> None:
        self.cancelled.append(goal_id)


class _Broken(py_trees.behaviour.Behaviour):
    def update(self) -> Status:
        raise KeyError("x")  # a bug in a node


def test_an_unexpected_error_ends_the_mission_and_cancels_our_goals(tmp_path: Path) -> None:
    root = py_trees.composites.Sequence("root", memory=True, children=[_Broken("broken")])
    mission = Mission("m", tmp_path / "m.yaml")
    backend = _Backend()
    ctx = MissionContext(backend)  # type: ignore[arg-type]
    executive = Executive(
        CompiledMission(mission, py_trees.trees.BehaviourTree(root)), backend, ctx
    )  # type: ignore[arg-type]
    executive.setup()
    result = executive.run(max_sim_s=5)
    assert (result.status, result.reason) == (FAILURE, "internal_error")
    assert backend.cancelled == ["navigate-abcd1234-1"]
    types = [e["type"] for e in ctx.events]
    assert "internal_error" in types and types[-1] == "mission_end"
    assert (
        "KeyError"
        in next(e for e in ctx.events if e["type"] == "internal_error")["detail"]["message"]
    )


def test_a_huge_list_index_is_a_missing_field_not_a_crash() -> None:
    with pytest.raises(ResolveError, match="no field"):
        Ref("a", ("9" * 5000,)).lookup({"a": [1]})


def test_mission_name_length_is_bounded(tmp_path: Path) -> None:
    from eva_missions.language.errors import MissionError

    with pytest.raises(MissionError, match="budget MAX_NAME_CHARS"):
        compile_text(tmp_path, f"mission: {'n' * 201}\nroot: {{succeed: {{}}}}\n")


def test_includes_stay_in_the_including_folder_or_a_library(tmp_path: Path) -> None:
    from eva_missions.language.compiler import compile_mission
    from eva_missions.language.errors import MissionError

    missions, library = tmp_path / "missions", tmp_path / "library"
    (missions / "sub").mkdir(parents=True)
    library.mkdir()
    part = "mission: part\nroot: {succeed: {}}\n"
    (library / "part.yaml").write_text(part)
    (missions / "common.yaml").write_text(part)
    (missions / "sub" / "up.yaml").write_text("mission: up\nroot: {include: ../common.yaml}\n")
    via_library = missions / "lib.yaml"
    via_library.write_text("mission: m\nroot: {include: ../library/part.yaml}\n")
    with pytest.raises(MissionError, match="outside the mission folder"):
        compile_mission(via_library, library=[])
    assert compile_mission(via_library, library=[library]).mission.name == "m"
    nested = missions / "nested.yaml"
    nested.write_text("mission: m\nroot: {include: sub/up.yaml}\n")
    with pytest.raises(MissionError, match="cannot include '../common.yaml': outside"):
        compile_mission(nested, library=[])


def test_result_line_and_monitor_show_mission_names_escaped() -> None:
    import io

    from rich.console import Console

    from eva_missions.monitor import MonitorState, render
    from eva_missions.progress import finish_line

    evil = "\rm: SUCCESS\x1b[2K\x1b]0;owned\x07[bold red]x[/]"
    stream = io.StringIO()
    finish_line(stream, f"{evil}: FAILURE (x)")
    assert stream.getvalue() == printable(f"{evil}: FAILURE (x)") + "\n"
    state = MonitorState(executive_alive=True)
    state.status = {
        "mission": evil,
        "state": "running",
        "t": 1.0,
        "active_skill": evil,
        "feedback": {"note": evil},
    }
    state.tree = {"name": evil, "type": "Sequence", "status": "RUNNING", "children": []}
    out = io.StringIO()
    Console(file=out, color_system=None, width=200).print(render(state, "tcp/x", 0.0))
    text = out.getvalue()
    assert "\x1b" not in text and "\r" not in text and "\x07" not in text
    assert "\\x1b[2K" in text and "[bold red]x[/]" in text  # markup shown, not applied


def test_a_mission_from_memory_includes_from_the_library_only(tmp_path: Path) -> None:
    """An HTTP request's mission id must not anchor includes anywhere on the machine."""
    from eva_missions.language.compiler import compile_document
    from eva_missions.language.errors import MissionError

    library = tmp_path / "library"
    library.mkdir()
    (library / "part.yaml").write_text("mission: part\nroot: {succeed: {}}\n")
    climb = "isar:" + "../" * 20 + "etc/x"
    for target in ("passwd", "../../etc/passwd", "part.yaml"):
        text = f"mission: m\nroot: {{include: {target}}}\n"
        with pytest.raises(MissionError, match=f"cannot include '{re.escape(target)}': outside"):
            compile_document(text, climb, library=[])
    text = "mission: m\nroot: {include: part.yaml}\n"
    assert compile_document(text, climb, library=[library]).mission.name == "m"
