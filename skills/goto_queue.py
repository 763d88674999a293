"""``goto_queue``: drive to the goals an operator sends while the mission runs (``eva goto``)."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from skills.base import ActionSkill

QUEUE = "goto_goals"  # the blackboard list the executive appends ``eva goto`` goals to
EPOCH = "goto_epoch"  # counted up by the executive when it withdraws the goals sent so far


class GotoQueue(ActionSkill):
    """Takes goals from the blackboard list ``goto_goals`` in order and drives to each.

    Succeeds once the queue has been empty for ``idle_s`` seconds; a goal that cannot
    be reached is recorded and skipped. A goal withdrawn while it is driven (``goto
    {replace: true}``, ``goto_cancel``: the executive counts ``goto_epoch`` up) has its
    navigate goal cancelled, is recorded as ``goto_replaced`` (another goal waits) or
    ``goto_cancelled``, and the next goal, if any, starts on the same tick.
    """

    action = "navigate"

    def on_start(self) -> None:
        super().on_start()
        self.idle_since = self.ctx.now()
        self.current: list[float] | None = None
        self.current_epoch = self._epoch()

    def _epoch(self) -> int:
        return int(self.ctx.blackboard.get(EPOCH, 0))

    def on_tick(self) -> Status:
        if self.goal_id is not None and self._epoch() != self.current_epoch:
            self._withdraw()
        return super().on_tick()

    def _withdraw(self) -> None:
        """The goal being driven was withdrawn: cancel it (the robot stops) and say why."""
        self.cancel_goal()
        replaced = bool(self.ctx.blackboard.get(QUEUE))
        kind = "goto_replaced" if replaced else "goto_cancelled"
        self.ctx.record(kind, self.name, goal=self.current)
        self.current, self.idle_since = None, self.ctx.now()

    def make_goal(self) -> dict[str, Any] | None:
        queue = self.ctx.blackboard.setdefault(QUEUE, [])
        if not queue:
            return None
        self.current = queue.pop(0)
        self.current_epoch = self._epoch()
        self.ctx.record("goto_start", self.name, goal=self.current)
        return {"pose": self.current, "tolerance": 0.1}

    def on_no_goal(self) -> Status:
        if self.ctx.now() - self.idle_since >= float(self.args["idle_s"]):
            return Status.SUCCESS
        self.feedback(waiting_s=round(self.ctx.now() - self.idle_since, 1))
        return Status.RUNNING

    def on_success(self, result: GoalResult) -> Status:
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
