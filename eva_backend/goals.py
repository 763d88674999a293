"""The goal table: one motion goal at a time, preemption, ownership and result retention.

Semantics (pinned by the conformance suite):

* A goal id is unique among the backend's last ``MAX_KEPT`` accepted goals; a second
  ``send_goal`` with such an id is rejected (``duplicate_goal``). Older ids are forgotten.
* One motion goal runs at a time. A new accepted goal preempts the running one, which
  ends ``aborted`` with reason ``preempted`` before the new one starts. A goal the
  server refuses itself (id, action, teleop, capability) preempts nothing; one the
  driver refuses in ``start_goal`` comes after the running goal was stopped.
* A goal ends once: ``succeeded``, ``aborted`` (``result.reason``) or ``canceled``.
* Every goal stays in snapshots while it runs and for ``RETENTION_S`` of backend time
  after it ends; ``result`` answers for any goal of the backend's lifetime (the last
  ``MAX_KEPT`` of them).
* Each goal may name its ``owner`` (the executive's liveliness key); the executive
  dead-man ends an owner's goals when it disappears.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass

from eva_backend.driver import MotionGoal
from eva_backend.messages import (
    ABORTED,
    CANCELED,
    EXECUTING,
    TERMINAL_STATES,
    GoalRecord,
    GoalResult,
    Progress,
    Reason,
)
from eva_backend.plans import PlanKeeper

log = logging.getLogger("eva.backend")

RETENTION_S = 5.0
MAX_KEPT = 1000


@dataclass
class _Active:
    record: GoalRecord
    runner: MotionGoal  # a driver's, or a velocity goal of the server
    plan: PlanKeeper


class GoalTable:
    def __init__(self, on_end: Callable[[GoalRecord], None]) -> None:
        self._records: OrderedDict[str, GoalRecord] = OrderedDict()
        self._active: _Active | None = None
        self._on_end = on_end

    # -- queries ------------------------------------------------------------------------
    def get(self, goal_id: str) -> GoalRecord | None:
        return self._records.get(goal_id)

    def known(self, goal_id: str) -> bool:
        return goal_id in self._records

    @property
    def active(self) -> GoalRecord | None:
        return self._active.record if self._active else None

    def recent(self, now: float) -> Iterator[GoalRecord]:
        """Running goals and those that ended within ``RETENTION_S``."""
        for record in self._records.values():
            if record.ended is None or now - record.ended <= RETENTION_S:
                yield record

    def owned_by(self, owner: str) -> list[GoalRecord]:
        return [r for r in self._records.values() if r.owner == owner and r.ended is None]

    # -- changes ------------------------------------------------------------------------
    def begin(self, record: GoalRecord, runner: MotionGoal) -> None:
        """Record an accepted goal that is now running (the old one was ended first)."""
        record.status = EXECUTING
        self._records[record.goal_id] = record
        while len(self._records) > MAX_KEPT:
            self._records.popitem(last=False)
        self._active = _Active(record, runner, PlanKeeper())

    def end_active(self, now: float, status: str, reason: str) -> GoalRecord | None:
        """Stop the running goal (cancel its runner) and end it with ``status``."""
        if self._active is None:
            return None
        active = self._active
        active.runner.cancel()
        self._finish(active.record, now, status, {"reason": reason})
        return active.record

    def cancel(self, goal_id: str, now: float, reason: str = Reason.CANCELED) -> bool:
        """Cancel a running goal; False when it is unknown or already ended."""
        record = self._records.get(goal_id)
        if record is None or record.status in TERMINAL_STATES:
            return False
        if self._active and self._active.record is record:
            self._active.runner.cancel()
        self._finish(record, now, CANCELED, {"reason": reason})
        return True

    def poll(self, now: float) -> None:
        """Refresh the running goal's feedback; end it when its runner says so."""
        if self._active is None:
            return
        active = self._active
        try:
            progress = active.runner.poll()
            if not isinstance(progress, Progress):
                raise TypeError(f"poll() returned {type(progress).__name__}, not Progress")
        except Exception as exc:  # a driver bug must not kill the server: end the goal
            log.exception("goal %s: the driver's poll() failed", active.record.goal_id)
            _cancel_quietly(active.runner)
            message = f"{type(exc).__name__}: {exc}"
            self._finish(
                active.record,
                now,
                ABORTED,
                {"reason": Reason.DRIVER_ERROR, "message": message.splitlines()[0][:200]},
            )
            return
        feedback = progress.feedback
        if "plan" in feedback:  # kept on the record, decimated (eva_backend.plans)
            feedback = feedback.copy()
            active.plan.update(active.record, feedback.pop("plan"), now)
        active.record.feedback = feedback
        if progress.done:
            self._finish(active.record, now, progress.status, progress.result)

    def _finish(self, record: GoalRecord, now: float, status: str, result: GoalResult) -> None:
        record.status = status
        record.result = result
        record.ended = now
        if self._active is not None and self._active.record is record:
            self._active = None
        self._on_end(record)


def _cancel_quietly(runner: MotionGoal) -> None:
    """Cancel a runner whose poll failed; its cancel may fail too (the same fault)."""
    try:
        runner.cancel()
    except Exception:  # noqa: BLE001 - the goal ends driver_error either way
        log.exception("the driver's cancel() failed after its poll() did")
