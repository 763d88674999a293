"""``recovery``: the backend's recovery behaviours, one kind or Nav2-style rounds."""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from skills.base import ActionSkill

AUTO_ROUND = ("clear_costmap", "spin", "wait", "back_up")


class Recovery(ActionSkill):
    """``kind: auto`` runs clear costmap, spin, wait, back up in turn, ``rounds`` times.

    A single kind succeeds when that behaviour completes; ``auto`` succeeds when a
    round completes and fails with ``blocked`` when every behaviour of every round
    was aborted (the robot cannot move at all).
    """

    action = "recovery"

    def on_start(self) -> None:
        super().on_start()
        kind = self.args["kind"]
        self.plan = list(AUTO_ROUND) * int(self.args["rounds"]) if kind == "auto" else [kind]
        self.step_index = 0
        self.succeeded = 0

    def make_goal(self) -> dict[str, Any] | None:
        if self.step_index >= len(self.plan):
            return None
        kind = self.plan[self.step_index]
        self.feedback(behaviour=kind, step=f"{self.step_index + 1}/{len(self.plan)}")
        return {"kind": kind}

    def _advance(self) -> Status:
        self.step_index += 1
        if self.args["kind"] != "auto" or self.step_index % len(AUTO_ROUND) == 0:
            if self.succeeded:
                return Status.SUCCESS
        goal = self.make_goal()
        if goal is None:
            return self.fail("blocked", "no recovery behaviour succeeded")
        status = self.send(goal)
        return Status.RUNNING if status is None else status

    def on_success(self, result: GoalResult) -> Status:
        self.succeeded += 1
        self.ctx.record("recovery_done", self.name, behaviour=self.plan[self.step_index])
        return self._advance()

    def on_aborted(self, reason: str) -> Status:
        if reason in ("backend_lost", "invalid_goal"):
            return self.fail(reason)
        self.ctx.record(
            "recovery_aborted", self.name, behaviour=self.plan[self.step_index], reason=reason
        )
        return self._advance()


Recovery.manifest = Manifest(
    name="recovery",
    doc="Get unstuck: clear the costmap, spin, wait, back up (auto: all, in rounds).",
    args=(
        Arg(
            "kind",
            "enum",
            "auto",
            "which behaviour",
            choices=("auto", "spin", "back_up", "wait", "clear_costmap"),
        ),
        Arg("rounds", "int", 1, "auto: how many rounds at most", None, 1, 10),
        Arg("timeout", "float", 120.0, "give up after this long", "s", 1.0, 3600.0),
    ),
    failure_reasons=("blocked", "timeout", "backend_lost"),
    factory=Recovery,
)
