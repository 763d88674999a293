"""Composites: sequence/fallback memory, reactive variants, parallel policies."""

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


def test_sequence_with_memory_does_not_retick_finished_children(tmp_path: Path) -> None:
    m = compile_text(
        tmp_path,
        """
mission: s
root:
  sequence:
    - fake_action: {ticks: 1}
    - fake_action: {ticks: 3}
""",
    )
    r = Runner(m)
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard["fake_action.starts"] == 1
    assert r.ctx.blackboard["fake_action_2.starts"] == 1


def test_reactive_sequence_rechecks_earlier_children_every_tick(tmp_path: Path) -> None:
    m = compile_text(
        tmp_path,
        """
mission: s
root:
  sequence:
    - set: {ok: true}
    - reactive_sequence:
        - check: "ok"
        - fake_action: {ticks: 5}
""",
    )
    r = Runner(m)
    r.tick(3)
    assert r.root.status == Status.RUNNING
    r.ctx.blackboard["ok"] = False
    assert r.tick() == Status.FAILURE
    assert r.events("goal_cancelled")  # the running action was halted


def test_fallback_tries_next_child_on_failure(tmp_path: Path) -> None:
    m = compile_text(
        tmp_path,
        """
mission: f
root:
  fallback:
    - fake_action: {result: failure}
    - fake_action: {ticks: 2}
""",
    )
    assert Runner(m).run() == Status.SUCCESS


def test_reactive_fallback_returns_to_higher_priority_child(tmp_path: Path) -> None:
    m = compile_text(
        tmp_path,
        """
mission: f
root:
  sequence:
    - set: {go: false}
    - reactive_fallback:
        - check: "go"
        - fake_action: {ticks: 50}
""",
    )
    r = Runner(m)
    r.tick(3)
    r.ctx.blackboard["go"] = True
    assert r.tick() == Status.SUCCESS
    assert r.events("goal_cancelled")


@pytest.mark.parametrize(
    "policy, expected, ticks",
    [
        ("all", Status.SUCCESS, 5),
        ("one", Status.SUCCESS, 1),
        ("{n: 2}", Status.SUCCESS, 3),
    ],
)
def test_parallel_policies(tmp_path: Path, policy: str, expected: Status, ticks: int) -> None:
    m = compile_text(
        tmp_path,
        f"""
mission: p
root:
  parallel:
    policy: {policy}
    children:
      - fake_action: {{ticks: 1}}
      - fake_action: {{ticks: 3}}
      - fake_action: {{ticks: 5}}
""",
    )
    r = Runner(m)
    status = r.run()
    assert status == expected
    assert r.backend.time == pytest.approx(ticks * 0.1)


def test_parallel_fails_when_success_becomes_impossible(tmp_path: Path) -> None:
    m = compile_text(
        tmp_path,
        """
mission: p
root:
  parallel:
    policy: {n: 2}
    children:
      - fake_action: {result: failure}
      - fake_action: {result: failure, ticks: 2}
      - fake_action: {ticks: 50}
""",
    )
    r = Runner(m)
    assert r.run() == Status.FAILURE
    assert r.backend.time == pytest.approx(0.2)
    assert r.events("goal_cancelled")  # the long one was halted


@pytest.mark.parametrize(
    "policy, expected", [("one", Status.RUNNING), ("{n: 1, failures: 1}", Status.FAILURE)]
)
def test_parallel_failures_ends_it_beside_a_child_that_never_ends(
    tmp_path: Path, policy: str, expected: Status
) -> None:
    """gas_survey's shape: the survey fails, the detector log runs for ever. With `one`
    success stays possible and the parallel runs on (a loaded run's survey failed and
    its mission never ended); `failures: 1` fails it and halts the log."""
    m = compile_text(
        tmp_path,
        f"""
mission: p
root:
  parallel:
    policy: {policy}
    children:
      - fake_action: {{result: failure, ticks: 2}}
      - running: {{}}
""",
    )
    r = Runner(m)
    assert r.run(limit=10) == expected


def test_parallel_n_out_of_range_is_a_validation_error(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="from 1 to 2"):
        compile_text(
            tmp_path,
            "mission: p\nroot:\n  parallel:\n    policy: {n: 3}\n"
            "    children: [{succeed: {}}, {succeed: {}}]\n",
        )
    with pytest.raises(MissionError, match="failures must be an integer from 1 to 2"):
        compile_text(
            tmp_path,
            "mission: p\nroot:\n  parallel:\n    policy: {n: 1, failures: 0}\n"
            "    children: [{succeed: {}}, {succeed: {}}]\n",
        )
    with pytest.raises(MissionError, match="'all', 'one' or"):
        compile_text(
            tmp_path,
            "mission: p\nroot:\n  parallel:\n    policy: {m: 1}\n"
            "    children: [{succeed: {}}, {succeed: {}}]\n",
        )


def test_every_node_gets_a_unique_readable_name(tmp_path: Path) -> None:
    m = compile_text(
        tmp_path,
        """
mission: n
root:
  sequence:
    - fake_action: {}
    - fake_action: {}
    - name: photo
      fake_action: {}
""",
    )
    names = [n.name for n in m.root.iterate()]
    assert sorted(names) == ["fake_action", "fake_action_2", "photo", "sequence"]
