"""The executive: ticks a compiled mission on the backend's clock and keeps its record.

Each cycle lets one tick period of backend time pass (``Backend.advance``), ticks the
tree once, records every node's status change as an event, samples the estimated path
and refreshes the progress line. It ends when the root succeeds or fails, when a
cancel is requested (SIGINT, SIGTERM, the API or ``eva cancel``) or when the backend is
lost. Nothing here sleeps on the wall clock.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import py_trees
import zenoh
from py_trees.common import Status

from eva_missions import protocol
from eva_missions.backend import Backend
from eva_missions.context import JournalWriteError, MissionContext
from eva_missions.control import ControlServer
from eva_missions.gridmap import FREE, UNKNOWN, GridMap
from eva_missions.language.budgets import BudgetExceeded
from eva_missions.language.compiler import CompiledMission
from eva_missions.nodes.suspend import resume_tree, suspend_tree
from eva_missions.protocol import Snapshot
from eva_missions.transport.errors import TransportError
from eva_missions.tree_wire import TreeMessages

SUCCESS, FAILURE, CANCELLED = "SUCCESS", "FAILURE", "CANCELLED"
PATH_PERIOD_S = 0.5
STOP_WAIT_S = 0.5  # a halted skill's robot must be still within this much backend time


# The failures a mission handled and went on from, as report.json's ``handled`` counts
# them, with the words of the result line (one, many).
HANDLED_WORDS = {
    "skipped": ("skipped", "skipped"),
    "default_answers": ("default answer", "default answers"),
    "retries": ("retry", "retries"),
    "checkpoints_skipped": ("checkpoint skipped", "checkpoints skipped"),
    "gotos_skipped": ("goto goal skipped", "goto goals skipped"),
}
# The journal events counted one each (default answers: an operator_answer by timeout).
HANDLED_EVENTS = {
    "skipped": "skipped",
    "retry": "retries",
    "checkpoint_skipped": "checkpoints_skipped",  # follow_route's on_unreachable: skip
    "goto_skipped": "gotos_skipped",  # goto_queue: an operator's goal not driven
}


@dataclass
class RunResult:
    status: str
    sim_time_s: float
    wall_time_s: float
    path: list[list[float]] = field(default_factory=list)
    reason: str | None = None
    # What ended it (FAILURE): the ``last_failure`` record, with the state machine's state
    # and outcome or the policy that let the failure through; None otherwise.
    cause: dict[str, Any] | None = None
    # Failures the mission handled and went on: skips, default answers, retries.
    handled: dict[str, int] = field(default_factory=dict)

    def summary(self) -> str:
        """The reason and the handled failures in words, for the result line ("" if none)."""
        parts = []
        if self.reason and self.status != SUCCESS:
            detail = (self.cause or {}).get("detail") or ""
            parts.append(f"{self.reason}: {detail}" if detail else self.reason)
        for key, (one, many) in HANDLED_WORDS.items():
            count = self.handled.get(key, 0)
            if count:
                parts.append(f"{count} {many if count > 1 else one}")
        return ", ".join(parts)


DIVERGED, RECOVERED = "localisation_diverged", "localisation_recovered"


def divergence_events(was: bool, seen: int, diverged: bool, count: int) -> list[tuple[str, bool]]:
    """The journal events ``(type, between_ticks)`` of one tick's localisation reading:
    ``diverged`` and the backend's count of episodes (``divergences``) now, against
    ``was`` and ``seen`` at the last tick. An episode that began and ended between the
    two, which the flag alone would hide, is a divergence and a recovery."""
    unseen = count - seen - (diverged and not was)
    if unseen > 0 and not diverged and not was:
        return [(DIVERGED, True), (RECOVERED, True)]
    if diverged != was:
        return [(DIVERGED if diverged else RECOVERED, False)]
    return []


class DivergenceWatch:
    """What the journal has seen of the backend's localisation: the flag and the count
    of episodes at the last tick. The count is taken as the backend reports it, also
    when it falls: a restarted backend counts from 0 again, and the episodes it counts
    from there are new ones."""

    def __init__(self) -> None:
        self.diverged = False
        self.count: int | None = None  # None: nothing read yet

    def read(self, diverged: bool, count: int) -> list[tuple[str, bool]]:
        """This tick's journal events (see :func:`divergence_events`)."""
        if self.count is None:  # a backend's episodes before this mission are not its
            self.count = count
        events = divergence_events(self.diverged, self.count, diverged, count)
        self.diverged, self.count = diverged, count
        return events


class HaltWatch:
    """A skill halted inside the tree (a guard took over, a higher branch won) cancels its
    goal; this confirms from the following ticks' snapshots that the robot then stands
    still: ``robot_stopped`` (``after_s``) once its velocity is zero, or
    ``robot_not_stopped`` when it still moves ``STOP_WAIT_S`` of backend time later. The
    watch ends without a word when a new goal is sent or teleop takes over meanwhile:
    another order moves the robot. (A pause, a cancel and the mission's end wait for the
    stop instead: ``Executive._wait_until_stopped``.)"""

    def __init__(self) -> None:
        self.since: float | None = None  # backend time of the halt watched
        self._goals = 0  # the backend's goals_sent at the halt

    def halted(self, t: float, goals_sent: int) -> None:
        if self.since is None:
            self.since, self._goals = t, goals_sent

    def look(self, t: float, snapshot: Snapshot, goals_sent: int) -> tuple[str, float] | None:
        """The event ``(type, after_s)`` that ends the watch now, if any."""
        if self.since is None:
            return None
        if goals_sent != self._goals or snapshot.get("teleop"):
            self.since = None
            return None
        after = round(t - self.since, 3)
        velocity: Mapping[str, Any] = snapshot.get("velocity") or {}
        if not velocity.get("linear") and not velocity.get("angular"):
            self.since = None
            return "robot_stopped", after
        if after >= STOP_WAIT_S:
            self.since = None
            return "robot_not_stopped", after
        return None


class Executive:
    def __init__(
        self,
        compiled: CompiledMission,
        backend: Backend,
        context: MissionContext,
        tick_s: float = 0.1,
        progress: Callable[[Executive], None] | None = None,
        control: ControlServer | None = None,
    ) -> None:
        self.compiled = compiled
        self.tree = compiled.tree
        self.backend = backend
        self.ctx = context
        self.tick_s = tick_s
        self.progress = progress
        self.control = control
        self.paused = False
        self._localisation = DivergenceWatch()
        self._halts = HaltWatch()
        self._skills: set[str] | None = None  # the tree's skills, read once
        self._map: GridMap | None = None  # the robot's map, for goto goals (read once)
        self._tree_messages = TreeMessages()
        self._last_status_t = -1e9
        self.path: list[list[float]] = []
        self._cancel = threading.Event()
        self._requests: queue.SimpleQueue[str] = queue.SimpleQueue()  # pause/resume
        self._nodes: list[py_trees.behaviour.Behaviour] | None = None
        self._last: list[Status] = []
        self._tree_changed = True  # the tree is published when a node's status changes
        self._last_path_t = -1e9
        self.started_t = 0.0
        self._wall_start = time.monotonic()
        if control is not None:  # every journal event goes on mission/event too
            context.event_sink = control.publish_event

    # -- control (thread-safe) ----------------------------------------------------------------
    def request_cancel(self) -> None:
        self._cancel.set()

    def pause(self) -> None:
        """Ask for a pause; safe from any thread. It only enqueues: the ticking thread
        applies it between ticks (the running skills halt in place, goals cancelled, the
        robot stops). ``paused`` turns true once applied."""
        self._requests.put("pause")

    def resume(self) -> None:
        """Ask to continue where the mission was; safe from any thread (enqueued, applied
        between ticks like ``pause``)."""
        self._requests.put("resume")

    def _apply_requests(self) -> None:
        """Apply pause/resume requests from other threads (on the ticking thread)."""
        while True:
            try:
                request = self._requests.get_nowait()
            except queue.Empty:
                return
            if request == "pause":
                self._pause_now()
            else:
                self._resume_now()

    def _pause_now(self) -> bool:
        """Halt the running skills in place (goals cancelled, robot stops); False if paused.
        Ticking thread only."""
        if self.paused:
            return False
        self.paused = True
        suspend_tree(self.tree.root)
        self._record_changes()
        self.ctx.record("mission_paused", self.compiled.mission.name)
        self._wait_until_stopped()
        return True

    def _resume_now(self) -> bool:
        """Continue where the mission was; False if it was not paused. Ticking thread only."""
        if not self.paused:
            return False
        self.paused = False
        resume_tree(self.tree.root)
        self.ctx.record("mission_resumed", self.compiled.mission.name)
        return True

    # -- running ---------------------------------------------------------------------------------
    def setup(self) -> None:
        self.ctx.backend = self.backend
        self.tree.setup(context=self.ctx)

    def run(self, max_sim_s: float | None = None) -> RunResult:
        """Run to the end. An unexpected error inside (a skill's bug, a budget spent) never
        escapes: the mission ends FAILURE (reason ``internal_error`` or
        ``budget_exceeded``), every active goal is cancelled and ``mission_end`` written."""
        try:
            self.begin()
            status, reason = self._loop(max_sim_s)
        except BudgetExceeded as exc:
            status, reason = self.abort("budget_exceeded", exc)
        except JournalWriteError as exc:  # the disk is full, gone, read-only: stop the robot
            status, reason = self.abort("journal_write_failed", exc)
        except Exception as exc:  # noqa: BLE001 - the one place that turns bugs into FAILURE
            status, reason = self.abort("internal_error", exc)
        return self.finish(status, reason)

    def abort(self, reason: str, exc: BaseException) -> tuple[str, str]:
        """End after an unexpected error: record it, stop the tree, cancel every goal this
        session still has on the backend (the robot stops), whatever else fails."""
        detail = f"{type(exc).__name__}: {exc}"[:1000]
        self.ctx.record(reason, self.compiled.mission.name, message=detail)
        try:
            self.tree.root.stop(Status.INVALID)
        except Exception as stop_exc:  # noqa: BLE001 - a broken node must not keep goals alive
            self.ctx.record("halt_error", None, message=f"{type(stop_exc).__name__}: {stop_exc}")
        self.cancel_all_goals()
        if not self.ctx.backend_lost:
            self._wait_until_stopped()
        return FAILURE, reason

    def cancel_all_goals(self) -> None:
        """Cancel every goal of this executive's session that the backend still runs."""
        tag = getattr(self.backend, "_session_tag", None)
        goals = (self.backend.snapshot or {}).get("goals") or {}
        for goal_id, goal in list(goals.items()):
            if goal.get("status") in protocol.TERMINAL_STATES:
                continue
            if tag is not None and f"-{tag}-" not in str(goal_id):
                continue  # another executive's goal
            try:
                self.backend.cancel_goal(str(goal.get("action")), str(goal_id))
                self.ctx.record("goal_cancelled", None, goal=goal_id)
            except TransportError:
                return  # the backend is gone: nothing left to stop

    def begin(self) -> None:
        """Record the start; ``tick()`` may be driven from outside after this (``eva watch``)."""
        self._wall_start = time.monotonic()
        self.started_t = self.backend.time
        if self.ctx.operator_seen is None:
            self.ctx.operator_seen = self.started_t  # comms_age counts from the start
        self.ctx.record(
            "mission_start",
            self.compiled.mission.name,
            params=self.compiled.mission.params,
            file=str(self.compiled.mission.path),
        )
        self._sample_path(force=True)

    def finish(self, status: str, reason: str | None) -> RunResult:
        self._sample_path(force=True)
        cause = self.ctx.blackboard.get("last_failure") if status == FAILURE else None
        cause = dict(cause) if isinstance(cause, dict) else None
        handled = self._handled()
        self.ctx.record(
            "mission_end",
            self.compiled.mission.name,
            status=status,
            reason=reason,
            **({"cause": cause} if cause else {}),
            handled=handled,
        )
        return RunResult(
            status,
            round(self.backend.time - self.started_t, 3),
            round(time.monotonic() - self._wall_start, 3),
            self.path,
            reason,
            cause,
            handled,
        )

    def _handled(self) -> dict[str, int]:
        """Counts of the failures the mission handled and went on from (from its events)."""
        counts = dict.fromkeys(HANDLED_WORDS, 0)
        for event in self.ctx.events:
            kind = event.get("type")
            if kind in HANDLED_EVENTS:
                counts[HANDLED_EVENTS[kind]] += 1
            elif kind == "operator_answer" and (event.get("detail") or {}).get("how") == "timeout":
                counts["default_answers"] += 1
        return counts

    def outcome(self) -> tuple[str, str | None] | None:
        """``(status, reason)`` once the root has finished, else None."""
        root = self.tree.root.status
        if root == Status.SUCCESS:
            return SUCCESS, None
        if root == Status.FAILURE:
            failure = self.ctx.blackboard.get("last_failure") or {}
            return FAILURE, failure.get("reason")
        return None

    def halt(self, wait: bool = True) -> None:
        """Stop the tree (goals cancelled) and wait until the robot stands still
        (``wait=False``: not, when another hand drives it now, such as an operator's)."""
        self._halt(wait)

    def halt_motion(self) -> None:
        """After a suspend from outside: wait (backend time) until the robot stands still."""
        self._record_changes()
        self._wait_until_stopped()

    def _loop(self, max_sim_s: float | None) -> tuple[str, str | None]:
        while True:
            if self._cancel.is_set():
                self._halt()
                return CANCELLED, "cancelled"
            self._apply_commands()
            self._apply_requests()
            try:
                self.backend.advance(self.tick_s)
            except TransportError as exc:
                return self._backend_lost(exc)
            if self.paused:
                self.hold()
                continue
            self.tick()
            if self.ctx.journal_failed is not None:  # even where a node caught it
                raise self.ctx.journal_failed
            done = self.outcome()
            if done is not None:
                self._wait_until_stopped()  # a mission ends with the robot standing still
                return done
            if max_sim_s is not None and self.backend.time - self.started_t >= max_sim_s:
                self._halt()
                return FAILURE, "mission_timeout"

    def tick(self) -> None:
        self._watch_localisation()
        self._watch_halt()
        halted = self.ctx.skills_halted
        self.tree.tick()
        self._record_changes()
        if self.ctx.skills_halted != halted:
            self._halts.halted(self.backend.time, self.backend.goals_sent)
        self._sample_path()
        self._publish()
        if self.progress is not None:
            self.progress(self)

    def hold(self) -> None:
        """A tick of a paused mission: none of its nodes run, but the path is sampled and
        the tree and status still go out (a monitor that joins now sees the pause)."""
        self._sample_path()
        self._publish()

    def _watch_halt(self) -> None:
        """The stop after a skill halted inside the tree (:class:`HaltWatch`)."""
        ended = self._halts.look(self.backend.time, self.backend.snapshot, self.backend.goals_sent)
        if ended is not None:
            self.ctx.record(ended[0], None, after_s=ended[1])

    def _watch_localisation(self) -> None:
        """Divergence of the pose estimate (from the particle spread) is an event, not hidden."""
        localisation: Mapping[str, Any] = self.backend.snapshot.get("localisation") or {}
        diverged = bool(localisation.get("diverged"))
        count = int(localisation.get("divergences") or 0)
        for kind, between_ticks in self._localisation.read(diverged, count):
            extra = {"between_ticks": True} if between_ticks else {}
            self.ctx.record(kind, None, spread=localisation.get("spread"), **extra)

    # -- control over zenoh ----------------------------------------------------------------------
    def _apply_commands(self) -> None:
        if self.control is None:
            return
        for name, query, request in self.control.pending():
            self.handle_command(name, query, request)

    def handle_command(self, name: str, query: zenoh.Query, request: dict[str, Any]) -> None:
        """One operator command from the control plane (``eva watch`` forwards them too)."""
        assert self.control is not None
        control = self.control
        self.ctx.operator_seen = self.backend.time
        if name == "pause":
            done = self._pause_now()
            why = {} if done else {"why": "already paused"}
            self._reply(query, {"ok": done, "state": self.state, **why})
        elif name == "resume":
            done = self._resume_now()
            why = {} if done else {"why": "not paused"}
            self._reply(query, {"ok": done, "state": self.state, **why})
        elif name == "cancel":
            self.request_cancel()
            self._reply(query, {"ok": True, "state": "cancelling"})
        elif name == "status":
            control.answer(query, self.status_record())
        elif name == "answer":
            self._answer(query, request)
        elif name == "capture":
            if not self._has_skill("save_frames"):
                control.refuse(query, "this mission saves no frames (no save_frames skill)")
                return
            count = int(self.ctx.blackboard.get("capture_requests", 0)) + 1
            self.ctx.blackboard["capture_requests"] = count
            self._reply(query, {"ok": True, "requests": count})
        elif name == "goto":
            self._goto(query, request)
        elif name == "goto_cancel":
            if not self._has_skill("goto_queue"):
                control.refuse(query, "this mission takes no goto goals (no goto_queue skill)")
                return
            driving = self._goto_driving()
            dropped = self._withdraw_goto("cancelled")
            self.ctx.record("goto_cancel_received", None, dropped=dropped)
            # ok=false when nothing was queued or driven: the order changed nothing
            self._reply(
                query, {"ok": bool(dropped or driving), "dropped": dropped, "driving": driving}
            )
        # "heartbeat": the contact itself is all it says

    def _goto(self, query: zenoh.Query, request: dict[str, Any]) -> None:
        """``{goal, replace?}``: queue the goal for the ``goto_queue`` skill; with
        ``replace`` the goals sent before are withdrawn first (the one being driven too)."""
        assert self.control is not None
        if not self._has_skill("goto_queue"):
            self.control.refuse(
                query, "this mission takes no goto goals (no goto_queue skill): none would run"
            )
            return
        goal, replace = _goto_goal(request.get("goal")), request.get("replace", False)
        if goal is None:
            self.control.refuse(query, "goal must be [x, y] or [x, y, yaw] (finite numbers)")
            return
        if not isinstance(replace, bool):
            self.control.refuse(query, "replace must be true or false")
            return
        problem = self._goal_problem(goal)
        if problem is not None:  # refused now: queued, it was dropped minutes later
            self.control.refuse(query, f"goal ({goal[0]:g}, {goal[1]:g}) {problem}")
            return
        dropped = self._withdraw_goto("replaced") if replace else 0
        queue = self.ctx.blackboard.setdefault("goto_goals", [])
        queue.append(goal)
        self.ctx.record("goto_received", None, goal=goal, replace=replace)
        self._reply(query, {"ok": True, "queued": len(queue), "dropped": dropped})

    def _goal_problem(self, goal: list[float]) -> str | None:
        """Why ``goal`` cannot be driven to on the robot's map (off it, in a wall, in
        unknown space), else None; the backend checks the rest when the goal is sent."""
        if self._map is None:
            wire = self.backend.info.get("map") if self.backend.info else None
            if wire is None:
                return None
            self._map = GridMap.from_wire(wire)
        x, y = goal[0], goal[1]
        if not self._map.contains(x, y):
            xmin, xmax, ymin, ymax = self._map.extent()
            return f"is off the map (x {xmin:g} to {xmax:g}, y {ymin:g} to {ymax:g})"
        value = self._map.value_at(x, y)
        if value == UNKNOWN:
            return "is in unknown space of the map"
        if value != FREE:
            return "is in a wall"
        return None

    def _goto_driving(self) -> bool:
        """Whether a ``goto_queue`` skill is driving to one of the operator's goals now."""
        return any(
            getattr(node, "goal_id", None) is not None and node.status == Status.RUNNING
            for node in self.tree.root.iterate()
            if getattr(getattr(node, "manifest", None), "name", None) == "goto_queue"
        )

    def _has_skill(self, skill: str) -> bool:
        """Whether the mission's tree (guards and subtrees included) holds ``skill``."""
        if self._skills is None:
            # Skills are the leaves with a manifest (skills/base.py, apart from this package).
            manifests = (getattr(node, "manifest", None) for node in self.tree.root.iterate())
            self._skills = {m.name for m in manifests if m is not None}
        return skill in self._skills

    def _withdraw_goto(self, reason: str) -> int:
        """Withdraw every goto goal: the queued ones are dropped (a ``goto_dropped`` event
        each) and ``goto_epoch`` counts up, so that a ``goto_queue`` skill driving a goal
        taken before cancels it (``goto_replaced`` / ``goto_cancelled``). Returns how many
        queued goals were dropped."""
        queue = self.ctx.blackboard.setdefault("goto_goals", [])
        dropped, queue[:] = list(queue), []
        for goal in dropped:
            self.ctx.record("goto_dropped", None, goal=goal, reason=reason)
        self.ctx.blackboard["goto_epoch"] = int(self.ctx.blackboard.get("goto_epoch", 0)) + 1
        return len(dropped)

    def _answer(self, query: zenoh.Query, request: dict[str, Any]) -> None:
        assert self.control is not None
        operator = self.ctx.operator
        if operator is None:
            self.control.refuse(query, "this mission asks no questions")
            return
        try:
            target = operator.find_open(request.get("qid"))
            held = self._held_reason()
            if not target.listening(self.backend.time, 2 * self.tick_s + 1e-6):
                # Taken now, it would only be seen when the node runs again (after a guard's
                # whole return to the dock, say): refuse it, saying why, rather than apply
                # it silently minutes later.
                raise LookupError(
                    f"question {target.qid} cannot be answered now: "
                    f"{held or 'its node is not running'}; answer again when "
                    "the mission resumes"
                )
            question = operator.answer(target.qid, str(request.get("text", "")))
        except (KeyError, ValueError, LookupError) as exc:
            # A KeyError's str() is the repr of its message: take the message itself.
            why = str(exc.args[0]) if exc.args else type(exc).__name__
            self.ctx.record(
                "operator_answer_refused",
                None,
                qid=request.get("qid"),
                text=str(request.get("text", ""))[:80],
                message=why,
            )
            self.control.refuse(query, f"mission {self.compiled.mission.name}: {why}")
            return
        self.ctx.record("operator_answer", None, qid=question.qid, text=request.get("text"))
        self._reply(query, {"ok": True, "qid": question.qid, "answer": question.answer})

    def _reply(self, query: zenoh.Query, answer: dict[str, Any]) -> None:
        """Answer an operator command, naming the mission that answered (a tool pointed at
        the wrong control endpoint then sees whose run it reached)."""
        assert self.control is not None
        self.control.answer(query, {**answer, "mission": self.compiled.mission.name})

    def _held_reason(self) -> str | None:
        """Why the mission's nodes are not running now (paused, a guard, teleop), or None."""
        if self.paused:
            return "the mission is paused"
        from eva_missions.nodes.guards import Guarded

        for node in self.tree.root.iterate():
            if isinstance(node, Guarded) and node.active is not None:
                guard = node.guards[node.active]
                return f"guard '{guard.node.name}' ({guard.when.source}) holds the mission"
        if self.backend.snapshot.get("teleop"):
            return "the operator holds teleop"
        return None

    def open_questions(self) -> list[dict[str, Any]]:
        """The mission's open operator questions, as shown in its status."""
        operator = getattr(self.ctx, "operator", None)
        if operator is None:
            return []
        now, slack = self.backend.time, 2 * self.tick_s + 1e-6
        held = self._held_reason()
        questions = []
        for question in operator.questions():
            record = question.status(now)
            if not question.listening(now, slack):
                record["held"] = held or "its node is not running"
            questions.append(record)
        return questions

    @property
    def state(self) -> str:
        return "paused" if self.paused else "running"

    def status_record(self) -> dict[str, Any]:
        skill = self.ctx.active_skill
        return {
            "mission": self.compiled.mission.name,
            "state": self.state,
            "t": self.backend.time,
            "active_skill": skill,
            "feedback": self.ctx.feedback.get(skill or "", {}),
            "pose": list(self.backend.pose),
            "battery": self.backend.snapshot.get("battery"),
            "teleop": bool(self.backend.snapshot.get("teleop")),
            "questions": self.open_questions(),
        }

    def _publish(self) -> None:
        if self.control is None:
            return
        due = self.backend.time - self._last_status_t >= 1.0
        # the tree at each change, and again each second for monitors that join late
        if due or self._tree_changed:
            self._tree_changed = False
            self.control.publish_tree(self._tree_messages.message(self.tree.root))
        if due:
            self._last_status_t = self.backend.time
            self.control.publish_status(self.status_record())

    def _backend_lost(self, exc: Exception) -> tuple[str, str]:
        self.ctx.backend_lost = True
        self.ctx.record("backend_lost", None, message=str(exc))
        self.tree.tick()  # running skills fail with reason backend_lost
        self._record_changes()
        self._halt()
        return FAILURE, "backend_lost"

    def _halt(self, wait: bool = True) -> None:
        """Stop every running node; skills cancel their backend goals (the robot stops)."""
        self.tree.root.stop(Status.INVALID)
        self._record_changes()
        if not self.ctx.backend_lost:
            if wait:
                self._wait_until_stopped()
            self._sample_path(force=True)

    def _wait_until_stopped(self) -> None:
        """Let backend time pass until the robot reports zero velocity (at most STOP_WAIT_S)."""
        halted_at = self.backend.time
        try:
            while self.backend.time - halted_at < STOP_WAIT_S:
                self.backend.advance(self.tick_s)
                velocity = self.backend.snapshot.get("velocity", {})
                if not velocity.get("linear") and not velocity.get("angular"):
                    self.ctx.record(
                        "robot_stopped", None, after_s=round(self.backend.time - halted_at, 3)
                    )
                    return
        except TransportError:
            return
        self.ctx.record("robot_not_stopped", None, after_s=STOP_WAIT_S)

    # -- record ------------------------------------------------------------------------------------
    def _record_changes(self) -> None:
        """An event for every node whose status changed since the last look.

        The trees are fixed once compiled, so the node list is walked once and the
        statuses compared by position: a plain loop, a fraction of the tree's own tick.
        """
        if self._nodes is None:
            self._nodes = list(self.tree.root.iterate())
            self._last = [Status.INVALID] * len(self._nodes)
        last = self._last
        for index, node in enumerate(self._nodes):
            status = node.status
            if status is not last[index]:
                self._tree_changed = True
                self.ctx.record("status", node.name, status=status.name, previous=last[index].name)
                last[index] = status

    def _sample_path(self, force: bool = False) -> None:
        t = self.backend.time
        if force or t - self._last_path_t >= PATH_PERIOD_S - 1e-9:
            self._last_path_t = t
            x, y, yaw = self.backend.pose
            self.path.append([round(t, 3), round(x, 4), round(y, 4), round(yaw, 4)])


def _goto_goal(goal: Any) -> list[float] | None:
    """``[x, y]`` or ``[x, y, yaw]`` of finite numbers as floats, else None."""
    if not isinstance(goal, list) or len(goal) not in (2, 3):
        return None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in goal):
        return None
    values = [float(v) for v in goal]
    return values if all(math.isfinite(v) for v in values) else None
