"""Guards: preempt the root while their condition holds, run to completion, resume in place."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text, fake_skills
from py_trees.common import Status

from eva_missions.language.errors import MissionError


@pytest.fixture(autouse=True)
def _fakes():
    with fake_skills():
        yield


MISSION = """
mission: g
guards:
  - {when: "battery < 0.2", do: {fake_action: {ticks: 3}}}
  - {when: "alarm", do: {fake_action: {ticks: 1}}}
root:
  sequence:
    - set: {alarm: false}
    - fake_route: {points: 3, ticks: 4}
"""


def test_guard_preempts_and_mission_resumes_in_place(tmp_path: Path) -> None:
    m = compile_text(tmp_path, MISSION)
    assert m.mission.guards[0]["when"] == "battery < 0.2"
    r = Runner(m)
    r.tick(6)  # route at checkpoint 1
    r.backend.snapshot["battery"] = 0.1
    r.tick()
    assert r.events("guard_preempt")[0]["detail"]["guard"] == 0
    assert r.events("goal_cancelled")  # route goal halted
    r.backend.snapshot["battery"] = 0.9  # cleared at once, but the do runs to completion
    r.tick()
    assert not r.events("guard_resume")
    r.tick()
    assert r.events("guard_done") and r.events("guard_resume")
    assert r.run() == Status.SUCCESS
    assert [e["detail"]["checkpoint"] for e in r.events("goal_sent")] == [0, 1]


def test_first_listed_guard_has_priority(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, MISSION))
    r.tick(2)
    r.ctx.blackboard["alarm"] = True
    r.backend.snapshot["battery"] = 0.1
    r.tick()
    assert r.events("guard_preempt")[0]["detail"]["guard"] == 0


def test_guard_that_still_holds_runs_again(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, MISSION), battery=0.1)
    r.tick(10)
    assert r.ctx.blackboard["fake_action.starts"] >= 3
    assert "fake_route.goals" not in r.ctx.blackboard


def test_failing_guard_fails_the_mission(tmp_path: Path) -> None:
    r = Runner(
        compile_text(
            tmp_path,
            """
mission: g
guards: [{when: "battery < 0.2", do: {fail: dock_lost}}]
root: {running: {}}
""",
        ),
        battery=0.1,
    )
    assert r.run() == Status.FAILURE
    assert r.ctx.blackboard["last_failure"]["reason"] == "guard_failed"


def test_guard_condition_errors_are_validation_errors(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="unknown name 'nope'"):
        compile_text(
            tmp_path,
            "mission: g\nguards: [{when: 'nope > 1', do: {succeed: {}}}]\nroot: {succeed: {}}\n",
        )
