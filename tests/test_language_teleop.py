"""teleop_override: takeover suspends the mission, release resumes it in place."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text, fake_skills
from py_trees.common import Status


@pytest.fixture(autouse=True)
def _fakes():
    with fake_skills():
        yield


def test_takeover_pauses_and_release_resumes(tmp_path: Path) -> None:
    m = compile_text(
        tmp_path, "mission: t\nteleop_override: true\nroot:\n  fake_route: {points: 3, ticks: 4}\n"
    )
    assert m.mission.teleop_override is True
    r = Runner(m)
    r.tick(5)
    r.backend.snapshot["teleop"] = True
    assert r.tick(20) == Status.RUNNING
    assert len(r.events("teleop_takeover")) == 1
    assert r.events("goal_cancelled")[0]["detail"]["checkpoint"] == 1
    r.backend.snapshot["teleop"] = False
    assert r.run() == Status.SUCCESS
    assert r.events("teleop_release")
    assert [e["detail"]["checkpoint"] for e in r.events("goal_sent")] == [0, 1]


def test_without_override_teleop_flag_is_ignored(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, "mission: t\nroot:\n  fake_action: {ticks: 2}\n"))
    r.backend.snapshot["teleop"] = True
    assert r.run() == Status.SUCCESS
