"""Decorators: retry, repeat, timeout (sim seconds), invert, force_*, once, delay, rate."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text, fake_skills
from py_trees.common import Status

from eva_missions.language.errors import MissionError
from eva_missions.nodes.suspend import resume_tree, suspend_tree


@pytest.fixture(autouse=True)
def _fakes():
    with fake_skills():
        yield


def _run(tmp_path: Path, root: str, limit: int = 1000) -> Runner:
    r = Runner(compile_text(tmp_path, f"mission: d\nroot:\n{root}"))
    r.run(limit)
    return r


def test_retry_gives_n_more_attempts(tmp_path: Path) -> None:
    r = _run(tmp_path, "  retry: {times: 2, do: {fake_action: {result: failure}}}\n")
    assert r.root.status == Status.FAILURE
    assert r.ctx.blackboard["fake_action.starts"] == 3


def test_repeat_needs_n_successes(tmp_path: Path) -> None:
    r = _run(tmp_path, "  repeat: {times: 3, do: {fake_action: {}}}\n")
    assert r.root.status == Status.SUCCESS
    assert r.ctx.blackboard["fake_action.starts"] == 3


def test_timeout_counts_sim_seconds_and_halts_the_child(tmp_path: Path) -> None:
    r = _run(tmp_path, "  timeout: {seconds: 1.0, do: {fake_action: {ticks: 100}}}\n")
    assert r.root.status == Status.FAILURE
    assert r.backend.time == pytest.approx(1.1)  # started on the first tick, at 0.1
    assert r.ctx.blackboard["last_failure"]["reason"] == "timeout"
    assert r.events("goal_cancelled")


def test_timeout_does_not_count_suspended_time(tmp_path: Path) -> None:
    text = "mission: d\nroot:\n  timeout: {seconds: 2.0, do: {fake_action: {ticks: 12}}}\n"
    r = Runner(compile_text(tmp_path, text))
    r.tick(5)
    suspend_tree(r.root)
    r.backend.advance(100.0)  # a long pause
    resume_tree(r.root)
    assert r.run() == Status.SUCCESS


@pytest.mark.parametrize(
    "kind, child, expected",
    [
        ("invert", "{succeed: {}}", Status.FAILURE),
        ("invert", "{fail: {}}", Status.SUCCESS),
        ("force_success", "{fail: {}}", Status.SUCCESS),
        ("force_failure", "{succeed: {}}", Status.FAILURE),
        ("invert", "{do: {fail: {}}}", Status.SUCCESS),
    ],
)
def test_status_decorators(tmp_path: Path, kind: str, child: str, expected: Status) -> None:
    assert _run(tmp_path, f"  {kind}: {child}\n").root.status == expected


def test_once_runs_its_child_only_once(tmp_path: Path) -> None:
    r = _run(tmp_path, "  repeat: {times: 3, do: {once: {fake_action: {}}}}\n")
    assert r.root.status == Status.SUCCESS
    assert r.ctx.blackboard["fake_action.starts"] == 1


def test_delay_waits_before_the_child_starts(tmp_path: Path) -> None:
    r = Runner(
        compile_text(
            tmp_path, "mission: d\nroot:\n  delay: {seconds: 0.5, do: {fake_action: {}}}\n"
        )
    )
    r.tick(4)
    assert "fake_action.starts" not in r.ctx.blackboard
    assert r.run() == Status.SUCCESS
    assert r.backend.time == pytest.approx(0.6)  # delay started at 0.1


def test_rate_ticks_child_at_most_once_per_period(tmp_path: Path) -> None:
    r = _run(tmp_path, "  rate: {period: 0.5, do: {fake_action: {ticks: 3}}}\n")
    assert r.root.status == Status.SUCCESS
    assert r.backend.time == pytest.approx(1.1)  # child ticks at 0.1, 0.6, 1.1


@pytest.mark.parametrize(
    "root, message",
    [
        ("  retry: {do: {succeed: {}}}\n", "needs 'times'"),
        ("  retry: {times: -1, do: {succeed: {}}}\n", "must be >= 0"),
        ("  timeout: {seconds: fast, do: {succeed: {}}}\n", "must be a number"),
        ("  timeout: {seconds: 1}\n", "needs 'do'"),
        ("  repeat: {times: 0, do: {succeed: {}}}\n", "at least 1"),
    ],
)
def test_bad_decorators(tmp_path: Path, root: str, message: str) -> None:
    with pytest.raises(MissionError, match=message):
        compile_text(tmp_path, f"mission: d\nroot:\n{root}")
