"""Issue 19 (2): ``set`` computes with ``{expr: EXPR}``, within the language's budgets."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text
from py_trees.common import Status

from eva_missions.language.errors import MissionError

COUNTER = """mission: counted
params:
  step: {type: int, default: 2}
root:
  sequence:
    - set: {n: 0, tag: {expr_like: "n + 1"}}
    - repeat:
        times: 3
        do: {set: {n: {expr: "n + step"}}}
    - check: "n == 6"
"""


def test_set_expr_counts_with_parameters(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, COUNTER))
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard["n"] == 6
    assert r.ctx.blackboard["tag"] == {"expr_like": "n + 1"}  # other mappings are data


def test_state_machine_counts_retries(tmp_path: Path) -> None:
    text = """mission: retries
root:
  sequence:
    - set: {tries: 0}
    - state_machine:
        initial: attempt
        states:
          attempt:
            do:
              sequence:
                - set: {tries: {expr: "tries + 1"}}
                - fallback:
                    - sequence: [{check: "tries >= 3"}, {set: {outcome: ok}}]
                    - set: {outcome: again}
            on: {ok: done, again: attempt}
"""
    r = Runner(compile_text(tmp_path, text))
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard["tries"] == 3


def test_set_expr_errors_at_validation(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        compile_text(tmp_path, "mission: e\nroot:\n  set: {n: {expr: 'n +* 1'}, m: {expr: 'zz'}}\n")
    messages = [d.message for d in info.value.diagnostics]
    assert any(m.startswith("set n: syntax error") for m in messages), messages
    assert any("unknown name 'zz'" in m for m in messages), messages


def test_set_expr_runtime_budget(tmp_path: Path) -> None:
    text = (
        "mission: b\nroot:\n  sequence:\n    - set: {s: 'abcdefghij'}\n"
        "    - repeat: {times: -1, do: {set: {s: {expr: 's + s'}}}}\n"
    )
    r = Runner(compile_text(tmp_path, text))
    assert r.run() == Status.FAILURE
    failure = r.ctx.blackboard["last_failure"]
    assert failure["reason"] == "invalid_argument" and "budget" in failure["detail"]
