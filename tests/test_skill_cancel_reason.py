"""A goal the backend cancels from outside the mission fails its skill with the backend's
reason: ``teleop`` when the operator took over (docs/protocol.md); it was ``canceled``
for every cause, so a report could not tell a takeover from anything else."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from node_doubles import FakeBackend, Runner, compile_text
from py_trees.common import Status

from eva_missions import protocol

MISSION = "mission: m\nroot:\n  navigate: {goal: [1.0, 0.0]}\n"


class CancellingBackend(FakeBackend):
    """Executes one goal, then cancels it as the real backend does, with ``reason``."""

    def __init__(self, reason: str | None) -> None:
        super().__init__()
        self.reason = reason
        self.status = protocol.EXECUTING

    def send_goal(self, action: str, goal: dict[str, Any]) -> tuple[str, str | None]:
        self.goals_sent += 1
        return "g1", None

    def goal_status(self, goal_id: str) -> dict[str, Any]:
        if self.time > 0.3:
            self.status = protocol.CANCELED
        result = {"reason": self.reason} if self.reason else {}
        return {"status": self.status, "feedback": {}, "result": result}

    def cancel_goal(self, action: str, goal_id: str) -> None:
        pass


@pytest.mark.parametrize(("reason", "failed"), [("teleop", "teleop"), (None, "canceled")])
def test_a_goal_cancelled_outside_the_mission_fails_with_its_reason(
    tmp_path: Path, reason: str | None, failed: str
) -> None:
    runner = Runner(compile_text(tmp_path, MISSION))
    runner.backend = runner.ctx.backend = CancellingBackend(reason)  # type: ignore[assignment]
    assert runner.run(20) == Status.FAILURE
    (end,) = runner.events("skill_end")
    assert end["detail"]["reason"] == failed
