"""Issue 19 (Also): '$name' in an expression says to drop the '$'; unknown names are
pinned at the name; 'did you mean' for a misspelt node; {last_failure} reads as text."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text
from py_trees.common import Status

from eva_missions.language.errors import MissionError


def _diagnostics(tmp_path: Path, text: str) -> list:
    with pytest.raises(MissionError) as info:
        compile_text(tmp_path, text)
    return info.value.diagnostics


def test_dollar_in_expression_says_drop_it(tmp_path: Path) -> None:
    (d,) = _diagnostics(
        tmp_path, 'mission: d\nparams:\n  low: 0.2\nroot:\n  check: "battery < $low"\n'
    )
    assert "written without '$' (write 'low', not '$low')" in d.message
    assert (d.line, d.col) == (5, 21)  # at the '$'


def test_unknown_name_is_pinned_at_the_name(tmp_path: Path) -> None:
    (d,) = _diagnostics(tmp_path, 'mission: d\nroot:\n  check: "battery > 0 and levle > 1"\n')
    assert "unknown name 'levle'" in d.message and (d.line, d.col) == (3, 27)


def test_misspelt_node_did_you_mean(tmp_path: Path) -> None:
    (d,) = _diagnostics(tmp_path, "mission: d\nroot:\n  navigat: {goal: [1, 0]}\n")
    assert "unknown node 'navigat' (did you mean 'navigate'?" in d.message


def test_last_failure_in_a_log_reads_as_text(tmp_path: Path) -> None:
    r = Runner(
        compile_text(
            tmp_path,
            "mission: d\nroot:\n  sequence:\n"
            "    - fallback: [{fail: no_gas}, {succeed: {}}]\n"
            "    - log: 'failed: {last_failure}'\n",
        )
    )
    assert r.run() == Status.SUCCESS
    message = r.events("log")[0]["detail"]["message"]
    assert message == "failed: node=fail, reason=no_gas", message
