"""A tree halted before its first tick: ``eva watch --schedule`` halts a round it started
in the same tick when a lockdown comes or the watch ends, so skills that never started
are terminated and must have nothing to cancel (it was an AttributeError)."""

from __future__ import annotations

from pathlib import Path

from node_doubles import Runner, compile_text
from py_trees.common import Status

ROUND = "mission: r\nroot:\n  follow_route: {waypoints: [[0.5, 0.5], [0, 0]]}\n"


def test_an_action_skill_halted_before_it_started_cancels_nothing(tmp_path: Path) -> None:
    runner = Runner(compile_text(tmp_path, ROUND))
    runner.root.stop(Status.INVALID)  # never ticked
    assert runner.root.status == Status.INVALID
    assert runner.events("skill_halted") == []  # it never ran: nothing to report
