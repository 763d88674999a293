"""Base classes of skill leaves, shaped like Nav2's BT action nodes.

``Skill`` is a py_trees behaviour that resolves its arguments when it starts, records
its start and end as events, and fails with a named reason (``self.fail(reason)``),
which goes to the report's events and to the blackboard as ``<node>.reason`` and
``last_failure`` so a mission can branch on it.

``ActionSkill`` drives one backend action at a time and never blocks a tick:

* first tick: ``make_goal()`` -> goal sent (rejected -> ``on_aborted(reason)``)
* each tick while running: ``on_wait_for_result(feedback)``; past ``timeout`` the goal is
  cancelled and ``on_timeout()`` decides
* result: ``on_success(result)`` / ``on_aborted(reason)`` / ``on_cancelled(reason)``; each may
  return RUNNING after sending a follow-up goal with ``self.send(goal)``
* halted (a higher branch, pause, guard, takeover, cancel): the goal is cancelled at
  once, so the robot stops on the backend's next step; ``on_halted()`` may save progress
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar, cast

import py_trees
from py_trees.common import Status

from eva_missions import protocol
from eva_missions.backend import Backend, Rejected
from eva_missions.context import RESERVED_NAMES, MissionContext
from eva_missions.language.values import ResolveError, resolve
from eva_missions.manifest import Manifest, check_value
from eva_missions.transport.errors import RemoteError, TransportError


class Skill(py_trees.behaviour.Behaviour):
    manifest: ClassVar[Manifest]
    # Backend capabilities (world_info's ``capabilities``) the skill cannot work without:
    # on a robot that lacks one, the skill fails ``unsupported`` at once instead of
    # waiting for data that never comes.
    needs: ClassVar[tuple[str, ...]] = ()

    def __init__(self, name: str, args: dict[str, Any]) -> None:
        super().__init__(name=name)
        self.raw_args = args
        self.args: dict[str, Any] = {}
        self._ctx: MissionContext | None = None  # set by setup(context=...)
        self.started_at = 0.0
        self.reason: str | None = None
        self._invalid: str | None = None  # why the resolved arguments do not fit

    @property
    def ctx(self) -> MissionContext:
        if self._ctx is None:  # a skill used without setup: a context of its own
            self._ctx = MissionContext()
        return self._ctx

    @ctx.setter
    def ctx(self, value: MissionContext) -> None:
        self._ctx = value

    # py_trees lifecycle --------------------------------------------------------------
    def setup(self, **kwargs: Any) -> None:
        context = kwargs.get("context")
        if isinstance(context, MissionContext):
            self.ctx = context

    def initialise(self) -> None:
        self.reason = None
        self.started_at = self.ctx.now()
        self.ctx.active_skill = self.name
        self.ctx.record("skill_start", self.name, skill=self.manifest.name)
        try:
            self.args = self._resolved_args()
            problem = self._argument_problem()
        except (ResolveError, ValueError) as exc:
            problem = str(exc)
        if problem is not None:
            self.args = {}
            self.reason = "invalid_argument"
            self._invalid = problem
        else:
            self._invalid = None
            self.on_start()

    def update(self) -> Status:
        if self._invalid is not None:
            return self.fail("invalid_argument", self._invalid)
        if self.reason is not None:  # on_start already failed
            return Status.FAILURE
        if self.ctx.backend_lost:
            return self.fail("backend_lost")
        missing = self._missing_capability()
        if missing is not None:
            return self.fail("unsupported", f"this robot has no {missing}")
        try:
            return self.on_tick()
        except RemoteError as exc:
            # The backend answered: it is there. "unsupported: ..." names what this robot
            # lacks (a camera topic that never appeared); anything else is its error.
            text = str(exc).split(": ", 1)[-1]
            if text.startswith("unsupported:"):  # (the reason says it: not twice)
                return self.fail("unsupported", text.removeprefix("unsupported:").strip())
            return self.fail("backend_error", text)
        except TransportError as exc:
            return self.fail("backend_lost", str(exc))

    def _missing_capability(self) -> str | None:
        if not self.needs or self.ctx.backend is None:
            return None
        declared = (self.ctx.backend.info or {}).get("capabilities")
        if not isinstance(declared, list):
            return None  # an older backend that does not say: try
        return next((need for need in self.needs if need not in declared), None)

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID and self.status == Status.RUNNING:
            self.on_halted()
            self.ctx.skills_halted += 1
            self.ctx.record("skill_halted", self.name, skill=self.manifest.name)
        elif new_status in (Status.SUCCESS, Status.FAILURE):
            detail: dict[str, Any] = {"skill": self.manifest.name, "outcome": new_status.name}
            if new_status == Status.FAILURE:
                detail["reason"] = self.reason or "failed"
            self.ctx.record("skill_end", self.name, **detail)
        if self.ctx.active_skill == self.name:
            self.ctx.active_skill = None

    # hooks -------------------------------------------------------------------------------
    def on_start(self) -> None:
        """Arguments are in ``self.args``; set up per-run state. May call ``fail``."""

    def on_tick(self) -> Status:
        raise NotImplementedError

    def on_halted(self) -> None:
        """Stopped from above while running; keep progress on the blackboard if useful."""

    # helpers ---------------------------------------------------------------------------
    def fail(self, reason: str, detail: str = "") -> Status:
        """FAILURE with ``reason``; ``detail`` defaults to the backend's words for a rejection."""
        detail = detail or getattr(reason, "message", "")
        reason = str(reason)
        self.reason = reason
        failure = {
            "node": self.name,
            "skill": self.manifest.name,
            "reason": reason,
            "detail": detail,
        }
        self.ctx.blackboard[f"{self.name}.reason"] = reason
        self.ctx.blackboard["last_failure"] = failure
        self.ctx.record("skill_failure", self.name, reason=reason, message=detail)
        return Status.FAILURE

    def feedback(self, **values: Any) -> None:
        self.ctx.feedback[self.name] = values
        self.feedback_message = ", ".join(f"{k}={_fmt(v)}" for k, v in values.items())

    def output(self, value: Any) -> None:
        """Write the skill's result to the blackboard variable named by ``output``."""
        name = self.args.get("output")
        if name:
            self.ctx.blackboard[str(name)] = value

    def elapsed(self) -> float:
        return self.ctx.now() - self.started_at

    @property
    def backend(self) -> Backend:
        if self.ctx.backend is None:
            raise TransportError("no backend is connected")
        return self.ctx.backend

    def _argument_problem(self) -> str | None:
        """Why a resolved argument does not fit the manifest, or None.

        The compiler checks literal arguments; a ``$ref`` is only known now, and a value
        of the wrong shape (a target without x/y, a goal ``[1, "a"]``, waypoints ``5``)
        must fail this skill with ``invalid_argument``, never reach its code.
        """
        for arg in self.manifest.args:
            if arg.name not in self.raw_args:
                continue
            problem = check_value(arg, self.args.get(arg.name))
            if problem:
                return f"{problem} (resolved at run time)"
        output = self.args.get("output")
        if isinstance(output, str) and output in RESERVED_NAMES:
            return f"'output' {output!r} is a reserved name (resolved at run time)"
        return None

    def _resolved_args(self) -> dict[str, Any]:
        values = {a.name: a.default for a in self.manifest.args if not a.required}
        values.update(resolve(self.raw_args, self.ctx.scope()))
        return values


class ActionSkill(Skill):
    """A skill that runs backend actions; subclasses implement ``make_goal``."""

    action: ClassVar[str]
    # Until on_start: a tree halted before its first tick (a lockdown in the tick a round
    # starts) terminates skills that never started, and those have no goal to cancel.
    goal_id: str | None = None
    goal_action: str = ""

    def on_start(self) -> None:
        self.goal_id = None
        self.goal_action = self.action
        self.goal_sent_at = self.ctx.now()

    def make_goal(self) -> dict[str, Any] | None:
        raise NotImplementedError

    def timeout(self) -> float | None:
        value = self.args.get("timeout")
        return float(value) if value else None

    def on_tick(self) -> Status:
        if self.goal_id is None:
            goal = self.make_goal()
            if goal is None:
                return self.on_no_goal()
            refused = self.send(goal)
            if refused is not None:
                return refused
        assert self.goal_id is not None  # send() accepted it
        # the snapshot's record of the goal, else action/<name>/result's answer
        record: Mapping[str, Any] | None = self.backend.goal_status(self.goal_id)
        if record is None:
            record = self._fetch_result()
        state = record.get("status")
        if state in (protocol.ACCEPTED, protocol.EXECUTING):
            limit = self.timeout()
            if limit is not None and self.elapsed() > limit:
                self.cancel_goal()
                return self.on_timeout()
            return self.on_wait_for_result(record.get("feedback", {}))
        self.goal_id = None
        result: protocol.GoalResult = record.get("result", {}) or {}
        if state == protocol.CANCELED and result.get("reason") == "executive_lost":
            # The backend's dead-man stopped the robot while our link was down; the link
            # is back (we are ticking): go on from where the mission was.
            return self._resend()
        if state == protocol.SUCCEEDED:
            return self.on_success(result)
        if state == protocol.CANCELED:
            return self.on_cancelled(str(result.get("reason") or "canceled"))
        # the backend's words for why go with the reason, as a rejection's do
        return self.on_aborted(
            Rejected(str(result.get("reason", "aborted")), result.get("message"))
        )

    def send(self, goal: dict[str, Any], action: str | None = None) -> Status | None:
        """Send a goal; returns None when accepted, else the status of ``on_aborted``."""
        self.goal_action = action or self.action
        goal_id, rejection = self.backend.send_goal(self.goal_action, goal)
        self.goal_sent_at = self.ctx.now()
        if rejection is not None:
            self.goal_id = None
            return self.on_aborted(rejection)
        self.goal_id = goal_id
        self._last_sent = (goal, self.goal_action)
        return None

    def _resend(self) -> Status:
        last = getattr(self, "_last_sent", None)
        if last is None:
            return self.fail("executive_lost")
        self.ctx.record("goal_resent", self.name, action=last[1], reason="executive_lost")
        status = self.send(*last)
        return Status.RUNNING if status is None else status

    def cancel_goal(self) -> None:
        if self.goal_id is not None and self.ctx.backend is not None and not self.ctx.backend_lost:
            try:
                self.backend.cancel_goal(self.goal_action, self.goal_id)
            except TransportError:
                pass  # the backend is gone: nothing left to stop
        self.goal_id = None

    def _fetch_result(self) -> protocol.GoalReply:
        """The goal fell out of the snapshot window: ask the backend directly."""
        backend = self.backend
        key = backend.keys.action(self.goal_action, "result")
        reply = backend.rpc.call(key, {"goal_id": self.goal_id})
        return cast(protocol.GoalReply, reply)  # action/<name>/result's answer

    def on_no_goal(self) -> Status:
        """``make_goal`` returned None: nothing (more) to do, or it failed."""
        return Status.FAILURE if self.reason else Status.SUCCESS

    # hooks (Nav2's on_wait_for_result / on_success / on_aborted / on_cancelled / on_timeout)
    def on_wait_for_result(self, feedback: protocol.GoalFeedback) -> Status:
        if feedback:
            self.feedback(**feedback)
        return Status.RUNNING

    def on_success(self, result: protocol.GoalResult) -> Status:
        return Status.SUCCESS

    def on_aborted(self, reason: str) -> Status:
        return self.fail(reason)

    def on_cancelled(self, reason: str = "canceled") -> Status:
        """Cancelled from outside the mission: the backend's reason (``teleop``: the
        operator took over) is the skill's."""
        return self.fail(reason)

    def on_timeout(self) -> Status:
        return self.fail("timeout", f"no result within {self.timeout():g} s")

    def on_halted(self) -> None:
        self.cancel_goal()

    def terminate(self, new_status: Status) -> None:
        if new_status == Status.INVALID:
            self.cancel_goal()
        super().terminate(new_status)


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.2f}" if math.isfinite(value) else str(value)
    return str(value)
