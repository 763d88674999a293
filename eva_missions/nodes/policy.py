"""Per-node ``on_failure`` policy: retry N times, then skip, abort or ask the operator.

* the child's SUCCESS / RUNNING pass through;
* on FAILURE, while retries are left: a ``retry`` event, RUNNING, and the child starts
  afresh on the next tick;
* then ``skip`` -> SUCCESS (event ``skipped``), ``abort`` -> FAILURE,
  ``ask_operator`` -> a question on ``ctx.operator`` (answers ``retry``, ``skip``,
  ``abort``); RUNNING until answered or until ``timeout`` sim seconds have passed
  (suspended time excluded), when ``default`` is taken. ``retry`` gives the child one
  more attempt (a ``retry`` event with ``by``: ``operator`` or ``default``; a failure
  asks again).
"""

from __future__ import annotations

from collections.abc import Iterator

import py_trees
from py_trees.common import Status

from eva_missions.nodes.base import LanguageDecorator, ensure_operator
from eva_missions.nodes.suspend import SuspendClock
from eva_missions.operator import ANSWERS


class OnFailure(LanguageDecorator):
    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        retries: int = 0,
        then: str = "abort",
        question: str = "",
        timeout: float | None = None,
        default: str = "abort",
    ) -> None:
        super().__init__(name, child)
        self.retries, self.then = retries, then
        self.question, self.timeout, self.default = question, timeout, default
        self.attempts = 0
        self.qid: str | None = None
        self.asked_at = 0.0
        self.clock = SuspendClock()

    def initialise(self) -> None:
        self.attempts = 0
        self._cancel_question()

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
        if self.qid is not None:
            answer = self._answer()
            if answer is None:
                self.status = Status.RUNNING
                yield self
                return
            if answer != "retry":
                yield from self._finish(
                    Status.SUCCESS if answer == "skip" else Status.FAILURE, answer
                )
                return
            # One more attempt, counted like the policy's own (report's handled.retries).
            self.attempts += 1
            self.ctx.record("retry", self.name, attempt=self.attempts, by=self._decided_by())
        yield from self.decorated.tick()
        status = self.decorated.status
        if status != Status.FAILURE:
            if status != Status.RUNNING:
                self.stop(status)
            self.status = status
            yield self
            return
        if self.attempts < self.retries:
            self.attempts += 1
            self.ctx.record("retry", self.name, attempt=self.attempts, of=self.retries)
            self.status = Status.RUNNING
            yield self
            return
        if self.then == "ask_operator":
            self._ask()
            self.status = Status.RUNNING
            yield self
            return
        yield from self._finish(
            Status.SUCCESS if self.then == "skip" else Status.FAILURE, self.then
        )

    def _finish(self, status: Status, how: str) -> Iterator[py_trees.behaviour.Behaviour]:
        if how == "skip":
            failure = self.ctx.blackboard.get("last_failure") or {}
            self.ctx.record(
                "skipped",
                self.name,
                child=self.decorated.name,
                reason=failure.get("reason"),
                by=self._decided_by(),
            )
        elif isinstance(self.ctx.blackboard.get("last_failure"), dict):
            # the failure goes on up: say which policy let it through, and how it decided
            self.ctx.blackboard["last_failure"] = {
                **self.ctx.blackboard["last_failure"],
                "policy": self.name,
                "by": self._decided_by(),
            }
        self.stop(status)
        yield self

    def _decided_by(self) -> str:
        """``policy`` (then: skip/abort), ``operator`` or ``default`` (the question timed out)."""
        if self.then != "ask_operator":
            return "policy"
        return getattr(self, "_answered_how", "operator")

    def _ask(self) -> None:
        text = self.question or f"'{self.decorated.name}' failed: retry, skip or abort?"
        self.qid = ensure_operator(self.ctx).ask(
            text, ANSWERS, self.timeout, self.default, self.name
        )
        self.asked_at = self.ctx.now()
        deadline = None if self.timeout is None else self.asked_at + self.timeout
        ensure_operator(self.ctx).poll(self.qid, self.asked_at, deadline)  # listened to now
        self.clock = SuspendClock()
        self.ctx.record(
            "operator_question",
            self.name,
            qid=self.qid,
            question=text,
            timeout=self.timeout,
            default=self.default,
        )

    def _answer(self) -> str | None:
        assert self.qid is not None
        channel = ensure_operator(self.ctx)
        self.asked_at += self.clock.resume(self.ctx.now())
        deadline = None if self.timeout is None else self.asked_at + self.timeout
        answer = channel.poll(self.qid, self.ctx.now(), deadline)
        how = "operator"
        if answer is None and self.timeout is not None:
            if self.ctx.now() - self.asked_at >= self.timeout - 1e-9:
                channel.close(self.qid, self.default, "timeout")
                answer, how = self.default, "timeout"
        if answer is not None:
            self._answered_how = "default" if how == "timeout" else how
            self.ctx.record("operator_answer", self.name, qid=self.qid, answer=answer, how=how)
            self.qid = None
        return answer

    def _cancel_question(self) -> None:
        if self.qid is not None:
            ensure_operator(self.ctx).close(self.qid, None, "cancelled")
            self.qid = None

    def on_suspend(self) -> None:
        if self.qid is not None:
            self.clock.suspend(self.ctx.now())

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self._cancel_question()

    def update(self) -> Status:  # not used: tick is overridden
        return self.decorated.status
