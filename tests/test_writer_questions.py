"""Issue 19 (1, 7): open operator questions are part of the mission status (eva status,
eva monitor); answers are taken at once or refused with the reason (a guard holding the
mission); operator commands name the mission that answered."""

from __future__ import annotations

import json
from pathlib import Path

from tests.conftest import eva, read_json, wait_until

MISSION = """mission: asks
guards:
  - when: "hold"
    do:
      sequence:
        - ask_operator: {question: "Docked. Release?", options: [ok], default: ok,
                         timeout: 600, output: released}
        - set: {hold: false}
root:
  sequence:
    - set: {hold: false}
    - parallel:
        - ask_operator: {question: "Gauge reads high. Continue?", options: [go, stop],
                         default: stop, timeout: 600, output: first}
        - sequence: [{wait: 3}, {set: {hold: true}}]
    - ask_operator: {question: "Second?", options: [yes, no], default: no, timeout: 600}
"""


def _status(control: str) -> dict:
    result = eva("status", "--connect", control, timeout=30)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def _questions(control: str) -> list[dict]:
    return _status(control).get("questions") or []


def test_open_questions_in_status_and_answers(tmp_path: Path, eva_run) -> None:
    mission = tmp_path / "asks.yaml"
    mission.write_text(MISSION)
    run = eva_run(str(mission), report=tmp_path / "r", speed="2")
    assert run.wait_for("operator_question", 60)
    assert wait_until(lambda: bool(_questions(run.control)), 20)
    question = _questions(run.control)[0]
    assert question["question"] == "Gauge reads high. Continue?"
    assert question["options"] == ["go", "stop"] and question["default"] == "stop"
    assert question["timeout_s"] == 600 and 0 < question["remaining_s"] <= 600
    assert question["deadline_t"] > 500
    monitor = eva("monitor", "--connect", run.control, "--once", timeout=30)
    assert "Gauge reads high" in monitor.stdout and "go/stop" in monitor.stdout, monitor.stdout
    # the guard takes the mission at t = 3 s until its own question is answered: an answer
    # to the first question now would wait unseen, so it is refused, saying why
    assert run.wait_for("guard_preempt", 30)
    assert wait_until(lambda: len(_questions(run.control)) == 2, 20)
    first, guard = _questions(run.control)
    assert "guard 'sequence" in first["held"] and "hold" in first["held"], first
    assert guard["question"] == "Docked. Release?" and "held" not in guard
    held = eva("answer", "go", "--qid", "q1", "--connect", run.control, timeout=30)
    assert held.returncode != 0
    assert "mission asks: question q1 cannot be answered now: guard" in held.stderr, held.stderr
    assert eva("answer", "ok", "--qid", "q2", "--connect", run.control).returncode == 0
    assert run.wait_for("guard_resume", 40)
    wrong = eva("answer", "maybe", "--connect", run.control, timeout=30)
    assert wrong.returncode != 0 and "not one of go, stop" in wrong.stderr, wrong.stderr
    unknown = eva("answer", "go", "--qid", "nosuch", "--connect", run.control, timeout=30)
    assert unknown.returncode != 0 and "no open question 'nosuch'" in unknown.stderr
    ok = eva("answer", "go", "--connect", run.control, timeout=30)
    assert ok.returncode == 0, ok.stderr
    assert "mission=asks" in ok.stdout and "answer=go" in ok.stdout
    assert wait_until(
        lambda: _questions(run.control)[:1] and _questions(run.control)[0]["question"] == "Second?",
        20,
    )
    paused = eva("pause", "--connect", run.control, timeout=30)
    assert "mission=asks" in paused.stdout, paused.stdout
    assert "paused" in eva("answer", "yes", "--connect", run.control, timeout=30).stderr
    eva("resume", "--connect", run.control, timeout=30)
    assert wait_until(
        lambda: eva("answer", "yes", "--connect", run.control, timeout=30).returncode == 0, 10
    )
    code, stderr = run.finish(60)
    assert code == 0, stderr
    report = read_json(tmp_path / "r" / "report.json")
    assert report["status"] == "SUCCESS"
    refused = [e for e in report["events"] if e["type"] == "operator_answer_refused"]
    assert any("guard" in e["detail"]["message"] for e in refused)
