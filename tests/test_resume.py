"""`eva run --resume DIR`: after the executive crashed, the route goes on where it was."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, STALL_GRACE, eva, read_json, wait_until

from eva_missions.journal import JournalError, load_journal, route_progress, unfinished_mission
from eva_missions.transport.session import free_loopback_endpoint

ROUTE = "route=[[1.0, -2.3], [2.75, -0.8], [0, 0], [3.5, 0.25]]"


def _reached(path: Path) -> list[int]:
    if not path.exists():
        return []
    lines = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [e["detail"]["index"] for e in lines if e["type"] == "checkpoint_reached"]


def test_a_crashed_run_resumes_without_visiting_checkpoints_again(tmp_path: Path) -> None:
    journal = tmp_path / "events.jsonl"
    crashed = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "run",
            "missions/route.yaml",
            "--report",
            str(tmp_path),
            "--speed",
            "2",
            "--param",
            ROUTE,
            "--control",
            free_loopback_endpoint(),
            *STALL_GRACE,
        ],
        cwd=ROOT,
        stderr=subprocess.DEVNULL,
    )
    try:
        assert wait_until(lambda: len(_reached(journal)) >= 2, 120)
    finally:
        crashed.send_signal(signal.SIGKILL)  # the executive dies: no report, no cleanup
        crashed.wait(10)
    before = _reached(journal)
    assert not (tmp_path / "report.json").exists()
    # A new run there would overwrite the only way back: refused, the journal kept.
    refused = eva("run", "missions/goto.yaml", "--report", str(tmp_path))
    assert refused.returncode == 2, refused.stderr
    assert "a run that never ended" in refused.stderr and "Traceback" not in refused.stderr
    assert _reached(journal) == before
    result = eva("run", "--resume", str(tmp_path), timeout=240)
    assert result.returncode == 0, result.stderr
    report = read_json(tmp_path / "report.json")
    kinds = [e["type"] for e in report["events"]]
    assert "resumed_from_journal" in kinds
    after = _reached(journal)[len(before) :]
    assert after == list(range(before[-1] + 1, 4))  # only the checkpoints not yet done
    assert report["params"]["route"][3] == [3.5, 0.25]  # parameters came from the journal


def test_journal_cut_short_by_a_crash_is_read(tmp_path: Path) -> None:
    path = tmp_path / "events.jsonl"
    path.write_text(
        '{"t": 0, "type": "mission_start", "node": "m", "detail": {"params": {}}}\n'
        '{"t": 1, "type": "checkpoint_start", "node": "r",'
        ' "detail": {"index": 0, "point": [1, 2]}}\n'
        '{"t": 2, "type": "checkpoint_reached", "node": "r", "detail": {"index": 0}}\n'
        '{"t": 3, "type": "checkp'
    )
    progress = route_progress(load_journal(path))
    assert progress["r"]["index"] == 1 and progress["r"]["visited"][0]["point"] == [1, 2]


def test_resume_without_a_journal_is_a_clear_error(tmp_path: Path) -> None:
    result = eva("run", "--resume", str(tmp_path))
    assert result.returncode == 2
    assert "events.jsonl is missing" in result.stderr and "Traceback" not in result.stderr
    with pytest.raises(JournalError, match="nothing.jsonl"):
        load_journal(tmp_path / "nothing.jsonl")


def test_only_a_journal_that_never_ended_is_unfinished(tmp_path: Path) -> None:
    path = tmp_path / "events.jsonl"
    assert unfinished_mission(path) is None  # none
    start = '{"t": 0, "type": "mission_start", "node": "patrol", "detail": {"params": {}}}\n'
    path.write_text(start + '{"t": 3, "type": "checkp')
    assert unfinished_mission(path) == "patrol"
    path.write_text(start + '{"t": 9, "type": "mission_end", "node": "patrol", "detail": {}}\n')
    assert unfinished_mission(path) is None  # it ended: a new run may take the folder
    path.write_text("not a journal\n")
    assert unfinished_mission(path) is None


def test_resuming_another_missions_journal_names_the_journal_s_mission(tmp_path: Path) -> None:
    start = {
        "t": 0,
        "type": "mission_start",
        "node": "goto",
        "detail": {"params": {"goal": [4.8, -1.0, 0.0]}, "file": "missions/goto.yaml"},
    }
    (tmp_path / "events.jsonl").write_text(json.dumps(start) + "\n")
    result = eva("run", "missions/patrol.yaml", "--resume", str(tmp_path))
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"eva run: --resume {tmp_path}: its journal is of mission 'goto' "
        "(missions/goto.yaml), not of missions/patrol.yaml: leave the mission file out to "
        "resume it"
    )
