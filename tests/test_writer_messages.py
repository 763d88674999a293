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


def test_misspelt_node_names_only_the_nearest(tmp_path: Path) -> None:
    (d,) = _diagnostics(tmp_path, "mission: d\nroot:\n  sequense: [{succeed: {}}]\n")
    assert d.message == "unknown node 'sequense' (did you mean 'sequence'?)"
    (d,) = _diagnostics(tmp_path, "mission: d\nroot:\n  zzqx: {}\n")
    assert d.message.startswith("unknown node 'zzqx' (known: ") and "sequence" in d.message


ALWAYS_GUARD = "guards:\n  - when: 'true'\n    do: {succeed: {}}\nroot: {succeed: {}}\n"


@pytest.mark.parametrize(
    ("text", "where", "always"),
    [
        ("root:\n  check: '5'\n", (3, 10), "true"),
        ("root:\n  check: 1 + 1 == 3\n", (3, 10), "false"),
        ("root:\n  check: 1 / 0\n", (3, 10), "an error"),
        (ALWAYS_GUARD, (3, 11), "true"),
    ],
)
def test_a_condition_that_reads_nothing_is_refused(
    tmp_path: Path, text: str, where: tuple[int, int], always: str
) -> None:
    (d,) = _diagnostics(tmp_path, "mission: d\n" + text)
    assert "reads no variable or parameter, so it is always " + always in d.message, d.message
    assert (d.line, d.col) == where


def test_a_condition_on_a_parameter_or_variable_is_fine(tmp_path: Path) -> None:
    text = (
        "mission: d\nparams:\n  go: true\n"
        "root:\n  sequence: [{check: go}, {check: robot.gas >= 0}]\n"
    )
    assert compile_text(tmp_path, text) is not None


def test_an_included_folder_or_missing_file_says_which(tmp_path: Path) -> None:
    (tmp_path / "lib").mkdir()
    (d,) = _diagnostics(tmp_path, "mission: d\nroot:\n  include: lib\n")
    assert d.message == "cannot read included file 'lib': a folder, not a file"
    (d,) = _diagnostics(tmp_path, "mission: d\nroot:\n  include: nope.yaml\n")
    assert d.message == "cannot read included file 'nope.yaml': no such file"


def test_a_non_ascii_name_is_told_ascii(tmp_path: Path) -> None:
    (d,) = _diagnostics(tmp_path, "mission: d\nroot:\n  succeed: {}\n  name: mål\n")
    assert "ASCII letters, digits and '_', starting with a letter" in d.message


def test_an_empty_value_is_named_so(tmp_path: Path) -> None:
    (d,) = _diagnostics(tmp_path, "mission: d\nroot:\n  wait: {seconds: }\n")
    assert d.message.endswith("'seconds' must be a number, got nothing (an empty value)")


def test_two_nodes_named_alike_in_one_file_are_refused(tmp_path: Path) -> None:
    text = (
        "mission: d\nsubtrees:\n  s:\n    root: {succeed: {}, name: ok}\n"
        "root:\n  sequence:\n    - use: s\n    - use: s\n"  # one place, used twice: fine
        "    - {wait: {seconds: 1}, name: pause}\n    - {wait: {seconds: 2}, name: pause}\n"
    )
    (d,) = _diagnostics(tmp_path, text)
    assert d.message.startswith("name 'pause' is already given to the node at line 9")
    assert d.line == 10
