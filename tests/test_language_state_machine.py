"""State machines: transitions, custom outcomes, validation of states and outcomes."""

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


def _machine(tmp_path: Path, states: str, initial: str = "a"):
    return compile_text(
        tmp_path,
        f"""
mission: sm
root:
  state_machine:
    initial: {initial}
    states:
{states}
""",
    )


def test_transitions_follow_outcomes_to_done(tmp_path: Path) -> None:
    m = _machine(
        tmp_path,
        """
      a: {do: {fake_action: {result: failure}}, on: {success: c, failure: b}}
      b: {do: {fake_action: {}}, on: {success: c}}
      c: {do: {succeed: {}}, on: {success: done}}
""",
    )
    r = Runner(m)
    assert r.run() == Status.SUCCESS
    assert [e["detail"]["state"] for e in r.events("state_enter")] == ["a", "b", "c"]


def test_abort_is_failure_and_unmapped_failure_aborts(tmp_path: Path) -> None:
    m = _machine(tmp_path, "      a: {do: {fail: {}}, on: {success: done}}\n")
    assert Runner(m).run() == Status.FAILURE


def test_custom_outcome_written_by_set_picks_the_transition(tmp_path: Path) -> None:
    m = _machine(
        tmp_path,
        """
      a: {do: {set: {outcome: blocked}}, on: {blocked: b, success: done}}
      b: {do: {set: {seen_b: true}}, on: {success: done}}
""",
    )
    r = Runner(m)
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard["seen_b"] is True


def test_one_transition_per_tick(tmp_path: Path) -> None:
    m = _machine(
        tmp_path,
        """
      a: {do: {succeed: {}}, on: {success: b}}
      b: {do: {succeed: {}}, on: {success: done}}
""",
    )
    r = Runner(m)
    assert r.tick() == Status.RUNNING
    assert r.tick() == Status.SUCCESS


def test_state_loops_rerun_the_state_node_afresh(tmp_path: Path) -> None:
    m = compile_text(
        tmp_path,
        """
mission: sm
root:
  sequence:
    - set: {go: false}
    - state_machine:
        initial: a
        states:
          a: {do: {fake_action: {}}, on: {success: b}}
          b: {do: {check: "go"}, on: {success: done, failure: a}}
""",
    )
    r = Runner(m)
    r.tick(8)  # set, then a, b, a, b, ... one state per tick
    assert r.ctx.blackboard["fake_action.starts"] >= 3
    r.ctx.blackboard["go"] = True
    assert r.run() == Status.SUCCESS


@pytest.mark.parametrize(
    "states, initial, message",
    [
        ("      a: {do: {succeed: {}}, on: {success: nowhere}}\n", "a", "unknown state 'nowhere'"),
        (
            "      a: {do: {succeed: {}}, on: {success: done}}\n      b: {do: {succeed: {}}}\n",
            "a",
            "state 'b' is unreachable",
        ),
        ("      a: {do: {succeed: {}}, on: {success: done}}\n", "zz", "initial state 'zz' is not"),
        ("      a: {do: {succeed: {}}, on: {jammed: done}}\n", "a", "unknown outcome 'jammed'"),
    ],
)
def test_bad_machines_are_validation_errors(
    tmp_path: Path, states: str, initial: str, message: str
) -> None:
    with pytest.raises(MissionError, match=message):
        _machine(tmp_path, states, initial)


def test_missing_initial_is_reported(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="needs 'initial'"):
        compile_text(
            tmp_path,
            "mission: x\nroot:\n  state_machine:\n    states:\n      a: {do: {succeed: {}}}\n",
        )


def _nested(inner_on: str, outer_on: str, odd: str = "odd") -> str:
    """A subtree whose machine writes the outcome 'odd', used by a state of the mission's."""
    return f"""
mission: nested
subtrees:
  inner:
    root:
      state_machine:
        initial: a
        states:
          a: {{do: {{set: {{outcome: {odd}}}}}, on: {inner_on}}}
root:
  state_machine:
    initial: s1
    states:
      s1: {{do: {{use: inner}}, on: {outer_on}}}
      s2: {{do: {{set: {{went: plain}}}}, on: {{success: done}}}}
      s3: {{do: {{set: {{went: odd}}}}, on: {{success: done}}}}
"""


def test_an_outcome_an_inner_machine_maps_is_used_up(tmp_path: Path) -> None:
    """The inner machine took 'odd' to finish: the outer one sees its plain success. (A
    computed outcome, which validation cannot know, lets the outer state map 'odd'.)"""
    text = _nested("{odd: done}", "{success: s2, odd: s3}", odd="{expr: \"'od' + 'd'\"}")
    r = Runner(compile_text(tmp_path, text))
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard.get("went") == "plain"


def test_an_outer_state_may_not_map_an_outcome_the_inner_machine_uses_up(
    tmp_path: Path,
) -> None:
    with pytest.raises(MissionError, match="unknown outcome 'odd' in state 's1'"):
        compile_text(tmp_path, _nested("{odd: done}", "{success: s2, odd: s3}"))


def test_an_outcome_the_inner_machine_does_not_map_reaches_the_outer_one(
    tmp_path: Path,
) -> None:
    r = Runner(compile_text(tmp_path, _nested("{success: done}", "{success: s2, odd: s3}")))
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard.get("went") == "odd"
