"""Subtree scoping (docs/semantics.md "Subtree scope"): a used subtree sees its
parameters, the shared names and what it writes itself; it writes back only its
declared outputs, under the names the ``use`` maps them to."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text, fake_skills
from py_trees.common import Status

from eva_missions.language.errors import MissionError
from eva_missions.nodes.scope import ScopedBoard


@pytest.fixture(autouse=True)
def _fakes():  # type: ignore[no-untyped-def]
    with fake_skills():
        yield


MEASURE = """
mission: scoped
subtrees:
  measure:
    params: {value: {type: int}}
    outputs: [result]
    root:
      sequence:
        - set: {scratch: $value}
        - set: {result: {expr: "scratch * 10"}}
root:
  sequence:
    - set: {scratch: 1}
    - use: measure
      with: {value: 2}
      outputs: {result: first}
    - use: measure
      with: {value: 3}
      outputs: {result: second}
    - use: measure
      with: {value: 4}
"""


def test_two_uses_keep_their_own_variables_and_outputs(tmp_path: Path) -> None:
    runner = Runner(compile_text(tmp_path, MEASURE))
    assert runner.run() == Status.SUCCESS
    board = runner.ctx.blackboard
    assert (board["first"], board["second"], board["result"]) == (20, 30, 40)
    assert board["scratch"] == 1  # the subtrees' own 'scratch' never reached the caller


def test_a_subtree_cannot_read_a_caller_variable_it_is_not_given(tmp_path: Path) -> None:
    text = """
mission: m
subtrees:
  peek:
    root: {log: "{secret}"}
root:
  sequence:
    - set: {secret: 42}
    - use: peek
"""
    with pytest.raises(
        MissionError, match="name 'secret' in expression is not visible in subtree 'peek'"
    ):
        compile_text(tmp_path, text)


def test_the_caller_cannot_read_an_undeclared_subtree_variable(tmp_path: Path) -> None:
    text = (
        MEASURE.replace("    outputs: [result]\n", "")
        .replace("      outputs: {result: first}\n", "")
        .replace("      outputs: {result: second}\n", "")
        + "    - log: '{result}'\n"
    )
    with pytest.raises(
        MissionError,
        match="'result' is written only inside subtree "
        "'measure'.*declare it in the subtree's outputs",
    ):
        compile_text(tmp_path, text)


@pytest.mark.parametrize(
    "change, message",
    [
        ("outputs: [result]", "outputs: [result, missing]"),
        ("outputs: {result: first}", "outputs: {nothing: first}"),
        ("outputs: [result]", "outputs: [robot]"),
        ("outputs: [result]", "outputs: result"),
    ],
)
def test_bad_outputs(tmp_path: Path, change: str, message: str) -> None:
    expected = {
        "outputs: [result, missing]": "declares output 'missing' but never writes it",
        "outputs: {nothing: first}": "has no output 'nothing' \\(outputs: result\\)",
        "outputs: [robot]": "'robot' is a reserved name",
        "outputs: result": "outputs must be a list of variable names",
    }[message]
    with pytest.raises(MissionError, match=expected):
        compile_text(tmp_path, MEASURE.replace(change, message, 1))


def test_outputs_only_beside_use_or_include(tmp_path: Path) -> None:
    text = "mission: m\nroot: {succeed: {}, outputs: {a: b}}\n"
    with pytest.raises(MissionError, match="'outputs' only goes with 'use' or 'include'"):
        compile_text(tmp_path, text)


def test_parameters_bound_to_caller_variables_are_read_live(tmp_path: Path) -> None:
    text = """
mission: m
subtrees:
  twice:
    params: {n: {type: int}}
    outputs: [doubled]
    root: {set: {doubled: {expr: "n * 2"}}}
root:
  sequence:
    - set: {count: 5}
    - use: twice
      with: {n: $count}
"""
    runner = Runner(compile_text(tmp_path, text))
    assert runner.run() == Status.SUCCESS
    assert runner.ctx.blackboard["doubled"] == 10


def test_failure_bookkeeping_is_shared_with_the_caller(tmp_path: Path) -> None:
    text = """
mission: m
subtrees:
  try_it:
    root: {fake_action: {result: failure, reason: jammed}}
root:
  fallback:
    - use: try_it
    - check: "last_failure.reason == 'jammed'"
"""
    runner = Runner(compile_text(tmp_path, text))
    assert runner.run() == Status.SUCCESS


def test_a_subtree_starts_with_fresh_variables_each_time(tmp_path: Path) -> None:
    # The second run must not see the first run's 'seen': the fallback's first branch
    # (check seen == 1) would then succeed and skip the set.
    text = """
mission: m
subtrees:
  once_each:
    outputs: [runs]
    params: {before: {type: int}}
    root:
      sequence:
        - set: {seen: 1}
        - set: {runs: {expr: "before + seen"}}
root:
  sequence:
    - set: {total: 0}
    - use: once_each
      with: {before: 0}
      outputs: {runs: total}
    - use: once_each
      with: {before: $total}
      outputs: {runs: total}
"""
    runner = Runner(compile_text(tmp_path, text))
    assert runner.run() == Status.SUCCESS
    assert runner.ctx.blackboard["total"] == 2
    assert "seen" not in runner.ctx.blackboard


def test_scoped_board_rules() -> None:
    outer = {"robot": {"battery": 1.0}, "mine": 1, "given": 7, "n.reason": "x"}
    board = ScopedBoard(outer, {"result": "caller_result"}, frozenset({"given"}))
    assert "mine" not in board  # not given: invisible
    assert board["given"] == 7 and board["robot"] == {"battery": 1.0}
    board["given"] = 8  # a parameter's variable is shadowed, not written
    assert outer["given"] == 7 and board["given"] == 8
    board["result"] = 3  # a declared output goes to the caller under its mapped name
    assert outer["caller_result"] == 3 and "result" not in outer
    board["last_failure"] = {"reason": "r"}  # shared bookkeeping
    board["node_2.progress"] = 4
    assert outer["last_failure"] == {"reason": "r"} and outer["node_2.progress"] == 4
    board["local"] = 5
    assert "local" not in outer
    assert set(board) >= {"local", "given", "result", "robot", "n.reason"}
