"""Issue 19 (5): the mission's reason is what ended it; skips and default answers are
counted and shown."""

from __future__ import annotations

from pathlib import Path

from node_doubles import Runner, compile_text
from py_trees.common import Status

from tests.conftest import eva, read_json

MACHINE = """mission: machine
root:
  state_machine:
    initial: work
    states:
      work: {do: {fail: stuck}, on: {failure: recover}}
      recover:
        do:
          fallback:
            - sequence: [{check: "nothing.here > 1"}, {set: {outcome: recovered}}]
            - set: {outcome: hopeless}
        on: {recovered: work, hopeless: abort}
"""


def test_state_machine_abort_names_state_and_outcome(tmp_path: Path) -> None:
    r = Runner(
        compile_text(
            tmp_path,
            MACHINE.replace("nothing.here", "missing").replace(
                "mission: machine", "mission: machine\nparams:\n  missing: {type: any, default: {}}"
            ),
        )
    )
    assert r.run() == Status.FAILURE
    failure = r.ctx.blackboard["last_failure"]
    assert failure["reason"] == "state_machine_abort"  # not the caught check_error
    assert (failure["state"], failure["outcome"]) == ("recover", "hopeless")


def test_plain_failure_through_a_state_keeps_its_reason(tmp_path: Path) -> None:
    text = (
        "mission: m\nroot:\n  state_machine:\n    initial: a\n    states:\n"
        "      a: {do: {fail: no_gas}, on: {failure: abort}}\n"
    )
    r = Runner(compile_text(tmp_path, text))
    assert r.run() == Status.FAILURE
    failure = r.ctx.blackboard["last_failure"]
    assert failure["reason"] == "no_gas" and failure["state"] == "a"


def test_result_line_and_report_show_the_cause_and_handled(tmp_path: Path) -> None:
    machine = tmp_path / "machine.yaml"
    machine.write_text(MACHINE.replace('"nothing.here > 1"', '"len(robot.pose) > 9"'))
    result = eva("run", str(machine), "--report", str(tmp_path / "a"), "--speed", "max")
    assert result.returncode == 1, result.stderr
    line = result.stdout.strip().splitlines()[-1]
    assert line.startswith(
        "machine: FAILURE (state_machine_abort: state 'recover' ended "
        "with outcome 'hopeless' -> abort)"
    ), line
    report = read_json(tmp_path / "a" / "report.json")
    assert report["reason"] == "state_machine_abort"
    assert report["cause"]["state"] == "recover"

    skip = tmp_path / "skip.yaml"
    skip.write_text(
        "mission: skip\nroot:\n  sequence:\n    - fail: no_gas\n"
        "      on_failure: {then: ask_operator, timeout: 1, default: skip}\n"
        "    - fail: blocked\n      on_failure: skip\n    - succeed: {}\n"
    )
    result = eva("run", str(skip), "--report", str(tmp_path / "b"), "--speed", "max")
    assert result.returncode == 0, result.stderr
    line = result.stdout.strip().splitlines()[-1]
    assert line.startswith("skip: SUCCESS (2 skipped, 1 default answer) after"), line
    assert f"report in {tmp_path / 'b'}/report.json" in line
    report = read_json(tmp_path / "b" / "report.json")
    assert report["handled"] == {
        "skipped": 2,
        "default_answers": 1,
        "retries": 0,
        "checkpoints_skipped": 0,
        "gotos_skipped": 0,
    }
    skipped = [e["detail"] for e in report["events"] if e["type"] == "skipped"]
    assert [(s["reason"], s["by"]) for s in skipped] == [
        ("no_gas", "default"),
        ("blocked", "policy"),
    ]


def test_checkpoints_a_route_skipped_are_counted_on_the_result_line(tmp_path: Path) -> None:
    # two points in walls: the route skips both, and SUCCESS must not read as a patrol done
    route = tmp_path / "route.yaml"
    route.write_text(
        "mission: route\nroot:\n  follow_route:\n"
        "    waypoints: [[-1.525, 0.875], [1.0, -2.3], [-1.525, 0.9]]\n"
        "    on_unreachable: skip\n"
    )
    result = eva("run", str(route), "--report", str(tmp_path / "r"), "--speed", "max")
    assert result.returncode == 0, result.stderr
    line = result.stdout.strip().splitlines()[-1]
    assert line.startswith("route: SUCCESS (2 checkpoints skipped) after"), line
    assert read_json(tmp_path / "r" / "report.json")["handled"]["checkpoints_skipped"] == 2


def test_state_entered_again_forgets_route_progress(tmp_path: Path) -> None:
    text = (
        "mission: m\nroot:\n  state_machine:\n    initial: a\n    states:\n"
        "      a: {do: {succeed: {}, name: first}, on: {success: b}}\n"
        "      b: {do: {succeed: {}, name: route}, on: {success: done}}\n"
    )
    r = Runner(compile_text(tmp_path, text))
    r.ctx.blackboard["first.progress"] = {"index": 2}  # the first state keeps it (--resume)
    r.ctx.blackboard["route.progress"] = {"index": 3}  # a transition starts afresh
    assert r.run() == Status.SUCCESS
    assert "route.progress" not in r.ctx.blackboard
    assert r.ctx.blackboard["first.progress"] == {"index": 2}
