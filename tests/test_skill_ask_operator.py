"""ask_operator: the question reaches `eva answer` over zenoh; a timeout takes the default."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from conftest import ROOT, eva, read_json, wait_until

from eva_missions.transport.session import free_loopback_endpoint

MISSION = """
mission: ask
root:
  sequence:
    - ask_operator:
        {question: "Go on with the inspection?", options: [yes, no], timeout: 60, default: no}
    - check: "answer == 'yes'"
"""


def _start(tmp_path: Path, control: str, mission: str) -> subprocess.Popen:
    path = tmp_path / "ask.yaml"
    path.write_text(mission)
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "run",
            str(path),
            "--report",
            str(tmp_path / "r"),
            "--speed",
            "4",
            "--control",
            control,
        ],
        cwd=ROOT,
        stderr=subprocess.PIPE,
        text=True,
    )


def test_the_operator_answers_with_eva_answer(tmp_path: Path) -> None:
    control = free_loopback_endpoint()
    process = _start(tmp_path, control, MISSION)
    try:
        journal = tmp_path / "r" / "events.jsonl"
        assert wait_until(
            lambda: journal.exists() and "operator_question" in journal.read_text(), 60
        )
        assert eva("answer", "maybe", "--connect", control).returncode == 1  # not an option
        answered = eva("answer", "yes", "--connect", control)
        assert answered.returncode == 0, answered.stderr
        _, stderr = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 0, stderr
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
