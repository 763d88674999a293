"""``goto_queue``: drive to the goals an operator sends while the mission runs (``eva goto``)."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from skills.base import ActionSkill

QUEUE = "goto_goals"  # the blackboard list the executive appends ``eva goto`` goals to


class GotoQueue(ActionSkill):
    """Takes goals from the blackboard list ``goto_goals`` in order and drives to each.

    Succeeds once the queue has been empty for ``idle_s`` seconds; a goal that cannot
    be reached is recorded and skipped.
    """

    action = "navigate"

    def on_start(self) -> None:
        super().on_start()
        self.idle_since = self.ctx.now()
        self.current: list[float] | None = None

    def make_goal(self) -> dict[str, Any] | None:
        queue = self.ctx.blackboard.setdefault(QUEUE, [])
        if not queue:
            return None
        self.current = queue.pop(0)
        self.ctx.record("goto_start", self.name, goal=self.current)
        return {"pose": self.current, "tolerance": 0.1}

    def on_no_goal(self) -> Status:
        if self.ctx.now() - self.idle_since >= float(self.args["idle_s"]):
            return Status.SUCCESS
        self.feedback(waiting_s=round(self.ctx.now() - self.idle_since, 1))
        return Status.RUNNING

    def on_success(self, result: dict[str, Any]) -> Status:
        self.ctx.record("goto_reached", self.name, goal=self.current)
        self.idle_since = self.ctx.now()
        return Status.RUNNING

    def on_aborted(self, reason: str) -> Status:
        self.ctx.record("goto_skipped", self.name, goal=self.current, reason=reason)
        self.idle_since = self.ctx.now()
        return Status.RUNNING

    def timeout(self) -> float | None:
        return None


GotoQueue.manifest = Manifest(
    name="goto_queue",
    doc="Drive to goals sent with `eva goto X Y` while the mission runs; done when idle.",
    args=(
        Arg(
            "idle_s",
            "float",
            30.0,
            "finish after this long without a new goal",
            "s",
            0.0,
            86400.0,
        ),
    ),
    failure_reasons=("backend_lost",),
    factory=GotoQueue,
)
