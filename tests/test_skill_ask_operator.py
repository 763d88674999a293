"""ask_operator: the question reaches `eva answer` over zenoh; a timeout takes the default."""

from __future__ import annotations

from pathlib import Path

from conftest import eva, read_json

MISSION = """
mission: ask
root:
  sequence:
    - ask_operator:
        {question: "Go on with the inspection?", options: [yes, no], timeout: 60, default: no}
    - check: "answer == 'yes'"
"""


def test_the_operator_answers_with_eva_answer(tmp_path: Path, eva_run) -> None:
    run = eva_run(str(_write(tmp_path, MISSION)), report=tmp_path / "r")
    assert run.wait_for("operator_question")
    assert eva("answer", "maybe", "--connect", run.control).returncode == 1  # not an option
    answered = eva("answer", "yes", "--connect", run.control)
    assert answered.returncode == 0, answered.stderr
    returncode, stderr = run.finish(60)
    assert returncode == 0, stderr
    events = read_json(tmp_path / "r" / "report.json")["events"]
    answer = next(
        e for e in events if e["type"] == "operator_answer" and e["node"] == "ask_operator"
    )
    assert answer["detail"]["answer"] == "yes" and answer["detail"]["how"] == "operator"


def test_no_answer_takes_the_default_after_the_timeout(tmp_path: Path) -> None:
    result = eva(
        "run",
        str(_write(tmp_path, MISSION.replace("timeout: 60", "timeout: 5"))),
        "--report",
        str(tmp_path / "r"),
    )
    assert result.returncode == 1  # default "no": the check fails
    events = read_json(tmp_path / "r" / "report.json")["events"]
    answer = next(e for e in events if e["type"] == "operator_answer")
    assert answer["detail"] == {"qid": "q1", "answer": "no", "how": "timeout"}
    asked = next(e for e in events if e["type"] == "operator_question")
    assert 4.9 <= answer["t"] - asked["t"] <= 5.3


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "ask.yaml"
    path.write_text(text)
    return path
