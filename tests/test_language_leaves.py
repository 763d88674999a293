"""Leaves: succeed, fail, running, wait (sim seconds), log templates, set, check."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text
from py_trees.common import Status

from eva_missions.language.errors import MissionError


def _runner(tmp_path: Path, root: str, params: str = "") -> Runner:
    return Runner(compile_text(tmp_path, f"mission: l\n{params}root:\n{root}"))


def test_wait_counts_backend_seconds(tmp_path: Path) -> None:
    r = _runner(tmp_path, "  wait: 1.5\n")
    assert r.run() == Status.SUCCESS
    assert r.backend.time == pytest.approx(1.6)  # counted from its first tick, at 0.1


def test_running_never_finishes_and_fail_sets_reason(tmp_path: Path) -> None:
    r = _runner(tmp_path, "  running: {}\n")
    assert r.tick(20) == Status.RUNNING
    r = _runner(tmp_path, "  fail: no_gas\n")
    assert r.run() == Status.FAILURE
    assert r.ctx.blackboard["last_failure"]["reason"] == "no_gas"


def test_log_renders_templates_with_params_and_blackboard(tmp_path: Path) -> None:
    r = _runner(
        tmp_path,
        "  sequence:\n    - set: {obstacle: {id: 7}}\n"
        "    - log: 'obstacle {obstacle.id} at radius {radius}'\n",
        params="params:\n  radius: {type: float, default: 1.5}\n",
    )
    assert r.run() == Status.SUCCESS
    assert r.events("log")[0]["detail"]["message"] == "obstacle 7 at radius 1.5"


def test_set_writes_resolved_values(tmp_path: Path) -> None:
    r = _runner(tmp_path, "  sequence:\n    - set: {a: 1}\n    - set: {b: $a, c: [$a, 2]}\n")
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard["b"] == 1 and r.ctx.blackboard["c"] == [1, 2]


@pytest.mark.parametrize("battery, expected", [(0.9, Status.SUCCESS), (0.1, Status.FAILURE)])
def test_check_evaluates_expressions(tmp_path: Path, battery: float, expected: Status) -> None:
    r = Runner(
        compile_text(
            tmp_path, "mission: c\nroot:\n  check: 'battery > 0.5 and robot.battery == battery'\n"
        ),
        battery=battery,
    )
    assert r.run() == expected


def test_bad_expression_is_reported_at_its_column(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        compile_text(tmp_path, "mission: c\nroot:\n  check: battery.__class__\n")
    d = info.value.diagnostics[0]
    assert (d.line, d.col) == (3, 10) and "not allowed" in d.message
    with pytest.raises(MissionError) as info:
        compile_text(tmp_path, "mission: c\nroot:\n  check: 'battery > > 1'\n")
    d = info.value.diagnostics[0]
    assert (d.line, d.col) == (3, 21) and "syntax error" in d.message


def test_calls_outside_the_whitelist_are_rejected(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="not allowed"):
        compile_text(tmp_path, "mission: c\nroot:\n  check: \"open('x')\"\n")
