"""suspend_tree / resume_tree: halt running leaves, keep composite memory, resume in place."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text, fake_skills
from py_trees.common import Status

from eva_missions.nodes.suspend import resume_tree, suspend_tree


@pytest.fixture(autouse=True)
def _fakes():
    with fake_skills():
        yield


MISSION = """
mission: s
root:
  sequence:
    - fake_action: {}
    - retry:
        times: 3
        do:
          sequence:
            - fake_route: {points: 4, ticks: 3}
            - fake_action: {}
"""


def test_suspend_halts_only_running_leaves_and_resume_continues_at_checkpoint(
    tmp_path: Path,
) -> None:
    r = Runner(compile_text(tmp_path, MISSION))
    r.tick(8)  # action done, route at checkpoint 2
    halted = suspend_tree(r.root)
    assert [n.name for n in halted] == ["fake_route"]
    assert r.events("goal_cancelled")[-1]["detail"]["checkpoint"] == 2
    assert r.root.status == Status.RUNNING  # composites keep their state
    r.backend.advance(50.0)
    resume_tree(r.root)
    assert r.run() == Status.SUCCESS
    sent = [e["detail"]["checkpoint"] for e in r.events("goal_sent")]
    assert sent == [0, 2]  # resumed at its checkpoint, not from the start
    assert r.ctx.blackboard["fake_action.starts"] == 1  # the first step did not run again
    reached = [e["detail"]["index"] for e in r.events("checkpoint_reached")]
    assert reached == [0, 1, 2, 3]


def test_stop_invalid_by_contrast_resets_the_sequence(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, MISSION))
    r.tick(8)
    r.root.stop(Status.INVALID)
    r.run()
    assert r.ctx.blackboard["fake_action.starts"] == 2  # started over


def test_suspend_is_idempotent_and_keeps_wait_progress(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, "mission: w\nroot:\n  wait: 1.0\n"))
    r.tick(5)
    suspend_tree(r.root)
    suspend_tree(r.root)
    r.backend.advance(30.0)
    resume_tree(r.root)
    assert r.run() == Status.SUCCESS
    assert r.backend.time == pytest.approx(30.0 + 1.1)
