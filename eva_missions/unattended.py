"""``eva watch --schedule``: a platform's day without anyone starting anything.

:class:`UnattendedWatcher` is the watcher of :mod:`eva_missions.watch` with a schedule's
rounds as its background. Each tick, in this order: platform lockdown messages, the
scheduler's new occurrences, alarms (they preempt a round, wait during a lockdown), the
alarm response, the round, the return home, and the next round to start. Between rounds
the robot goes home and charges; a round starts only when nothing is in its way (a
lockdown, ``intervention_needed``, a low battery, a blackout, a higher priority).

The watch clock is the backend's clock plus an epoch (``--clock-start``, default the
wall clock at the first start) kept in the state file, so schedules run in simulated
time exactly as they would in real time, and a restart goes on from the same date.
"""

from __future__ import annotations

import json
import queue
from contextlib import ExitStack
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import TYPE_CHECKING, Any

from eva_missions import protocol
from eva_missions.alarms import Alarm
from eva_missions.alerts import Alerts, Webhook
from eva_missions.backend import Backend
from eva_missions.executive import CANCELLED, FAILURE, Executive
from eva_missions.homing import CHARGE, DRIVE, HOME, IDLE, WAIT, Homing, at_dock
from eva_missions.language.compiler import CompiledMission, compile_document, compile_mission
from eva_missions.language.errors import MissionError
from eva_missions.lockdown import SITE_LOCKDOWN, Lockdown, rule_fires, site_message_applies
from eva_missions.protocol import Snapshot
from eva_missions.runner import new_context
from eva_missions.schedule import Schedule, Scheduler, iso, parse_time
from eva_missions.transport.errors import TransportError
from eva_missions.watch import GATHER_S, ActiveRun, TriggeredMission, Watcher
from eva_missions.watch_state import save_state

if TYPE_CHECKING:
    import zenoh

HOME_MISSION = {
    "mission": "return_home",
    "description": "Drive to the dock (eva watch charges and verifies).",
    "root": {"return_to_dock": {"charge": False}},
}
PLAN_EVERY_S = 1.0  # backend seconds between looks at the schedule
SAVE_EVERY_S = 30.0  # the state is saved at each change and at least this often
ROUND_FAILURES_ALERT = 3  # failed runs of one round in a row raise an alert
OWN_COMMANDS = ("lockdown", "release", "alerts", "acknowledge")
NOT_AUDITED = ("status", "heartbeat", "alerts")


class UnattendedWatcher(Watcher):
    def __init__(
        self,
        args: Any,
        params: dict[str, Any],
        triggered: list[TriggeredMission],
        session: Any,
        backend: Backend,
        report_dir: Path,
        schedule: Schedule,
        state_path: Path,
        saved: dict[str, Any] | None,
        webhook: Webhook | None,
    ) -> None:
        super().__init__(args, params, None, triggered, session, backend, report_dir)
        self.schedule = schedule
        self.state_path = state_path
        self._save_failed = False
        self._saved_deliveries = 0  # webhook deliveries in the state file
        self.homing = Homing(schedule.home_attempts)
        self.lockdown = Lockdown()
        self.webhook = webhook
        self.alerts = Alerts(on_new=self._alert_out)
        self.counter = 0
        self.round: dict[str, Any] | None = None
        self.home_run: ActiveRun | None = None
        self.dock_goal: str | None = None
        self.home_compiled: CompiledMission = compile_document(HOME_MISSION, "eva-watch:home")
        self.round_failures: dict[str, int] = {}
        self.state_seconds: dict[str, float] = {}
        self._next_plan = 0.0
        self._next_save = 0.0
        self._dirty = True
        self._idle_step = False
        self._status_t = -1.0
        self._last_t = backend.time
        self._site: queue.Queue[dict[str, Any]] = queue.Queue()
        for name in OWN_COMMANDS:
            self.control.inbox.serve(name, self.control.keys.mission(name))
        self._site_sub = session.declare_subscriber(SITE_LOCKDOWN, self._on_site)
        self._audit = (report_dir / "audit.jsonl").open("a", encoding="utf-8")
        self._journal = (report_dir / "watch-events.jsonl").open(
            "a" if saved else "w", encoding="utf-8"
        )
        self._restore(saved, args)

    def _on_site(self, sample: Any) -> None:
        try:
            self._site.put(protocol.decode(sample.payload.to_bytes()))
        except protocol.ProtocolError:
            pass  # a malformed platform message is not an order

    # -- clock, restore, save -----------------------------------------------------------------
    def now(self) -> datetime:
        return self.epoch + timedelta(seconds=self.backend.time)

    def _restore(self, saved: dict[str, Any] | None, args: Any) -> None:
        t = self.backend.time
        if saved is None:
            # whole seconds: the rounds' times are counted from here, and read as such
            start = args.clock_start or datetime.now(timezone.utc).replace(microsecond=0)
            self.epoch = start - timedelta(seconds=t)
            self.scheduler = Scheduler(self.schedule, start)
            # an occurrence at the very start is due too
            since = iso(start - timedelta(microseconds=1))
            self.scheduler.checked = {rnd.name: since for rnd in self.schedule.rounds}
            self.homing.go("start", 1.0, t)  # dock and charge before the first round
            self._event("watch_started", clock=iso(start), schedule=self.schedule.name)
            return
        clock = saved["clock"]
        self.epoch = parse_time(clock["epoch"])
        last = parse_time(clock["now"])
        if self.now() < last:  # a fresh backend restarted its clock: time goes on
            self.epoch = last - timedelta(seconds=t)
        self.scheduler = Scheduler(self.schedule, parse_time(clock["anchor"]))
        self.scheduler.restore(saved.get("scheduler", {}))
        self.lockdown = Lockdown.from_record(saved.get("lockdown"))
        self.homing.restore(saved.get("homing", {}))
        self.alerts.items = list(saved.get("alerts", []))
        self._resend_undelivered(saved.get("webhook") or [])
        self.counter = int(saved.get("counter", 0))
        self.alarms = list(saved.get("alarms", []))
        self.runs = list(saved.get("runs", []))
        self.round_failures = dict(saved.get("round_failures", {}))
        self.state_seconds = dict(saved.get("state_seconds", {}))
        self.events = _read_journal(self.report_dir / "watch-events.jsonl")
        now = iso(self.now())
        for run in self.scheduler.runs:
            if run["outcome"] == "running":
                run["outcome"], run["end"] = "interrupted", now
                run["skipped"] = "eva watch stopped during the run; recorded as interrupted"
                folder = self._round_folder(run)
                if folder.is_dir():  # its journal, up to the stop
                    run["report"] = folder.name
        for alarm in self.alarms:
            if alarm["outcome"] is None:
                alarm["outcome"] = "interrupted"
        self.homing.go("restart", 1.0, t)  # wherever the robot is, it goes home first
        self._event(
            "watch_restarted",
            clock=now,
            lockdown=self.lockdown.active,
            intervention_needed=self.homing.intervention_needed,
            queued=len(self.scheduler.pending()),
        )

    def _state(self) -> dict[str, Any]:
        return {
            "clock": {
                "epoch": iso(self.epoch),
                "now": iso(self.now()),
                "anchor": iso(self.scheduler.anchor),
            },
            "t": self.backend.time,
            "scheduler": self.scheduler.state(),
            "lockdown": self.lockdown.to_record(),
            "homing": self.homing.to_record(),
            "alerts": self.alerts.items,
            "counter": self.counter,
            "alarms": self.alarms,
            "runs": self.runs,
            "round_failures": self.round_failures,
            "state_seconds": self.state_seconds,
            "webhook": list(self.webhook.log) if self.webhook is not None else [],
        }

    def save(self) -> None:
        """Write the state file; a failure (a full disk) is one alert, not the end of the
        watch: the robot still answers alarms, and the next save tries again."""
        self._dirty = False  # (a failed save is tried again at the next change or period)
        self._next_save = self.backend.time + SAVE_EVERY_S
        state = self._state()
        self._saved_deliveries = len(state["webhook"])
        try:
            save_state(self.state_path, state)
        except OSError as exc:
            if not self._save_failed:
                self._save_failed = True
                why = exc.strerror or str(exc)
                self._alert("state_write_failed", f"cannot write {self.state_path}: {why}")
            return
        if self._save_failed:
            self._save_failed = False
            self._event("state_write_recovered")

    def close(self) -> None:
        self._site_sub.undeclare()
        self._audit.close()
        self._journal.close()
        if self.webhook is not None:
            self.webhook.close()
        super().close()

    # -- journal, audit, alerts ------------------------------------------------------------------
    def _event(self, type_: str, **detail: Any) -> None:
        super()._event(type_, **detail)
        # The watch clock on every event: after a restart the backend's t starts again at 0.
        record = self.events[-1]
        record["at"] = iso(self.now()) if hasattr(self, "epoch") else None
        if hasattr(self, "_journal"):
            self._journal.write(json.dumps(record, default=str) + "\n")
            self._journal.flush()
        self._dirty = True

    def _audit_command(self, name: str, request: dict[str, Any]) -> str:
        by = str(request.get("by") or "zenoh:anonymous")[:200]
        if name not in NOT_AUDITED:
            entry = {
                "t": round(self.backend.time, 3),
                "at": iso(self.now()),
                "command": name,
                "by": by,
                "request": {k: v for k, v in request.items() if k not in ("by", "v")},
            }
            self._audit.write(json.dumps(entry, default=str) + "\n")
            self._audit.flush()
        return by

    def _alert(self, kind: str, message: str, **detail: Any) -> None:
        alert = self.alerts.raise_alert(kind, message, iso(self.now()), self.backend.time, **detail)
        self._event("alert", id=alert["id"], kind=kind, message=message)

    def _stamp_alarm(self, record: dict[str, Any]) -> None:
        # raised_at is backend seconds, which start again at 0 after a restart
        record["raised_clock"] = iso(self.now())

    def _alert_out(self, alert: dict[str, Any]) -> None:
        if self.webhook is not None:
            self.webhook.send(alert)

    def _resend_undelivered(self, deliveries: list[dict[str, Any]]) -> None:
        """After a restart: the earlier deliveries stay on record, and every open alert
        the receiver has not taken (down, or the watcher killed before it was sent) is
        sent again. Delivery is at least once: a receiver dedupes on the alert's id."""
        if self.webhook is None:
            return
        self.webhook.log[:0] = [d for d in deliveries if isinstance(d, dict)]
        delivered = {d.get("id") for d in self.webhook.log if d.get("ok")}
        for alert in self.alerts.open():
            if alert["id"] not in delivered:
                self.webhook.send(alert)

    def finish_outputs(self) -> None:
        """Before watch.json is written: the webhook delivers what is queued (within its
        close's timeout), so the record lists every delivery, failed ones included."""
        if self.webhook is not None:
            self.webhook.close()

    # -- the loop -------------------------------------------------------------------------------
    def _finished(self) -> bool:
        return False  # an unattended watcher runs until cancelled or --duration

    def _tick_dt(self) -> float:
        alarms_due = len(self.alarm_queue) and not self.lockdown.active  # else they wait
        busy = self.active or self.background or self.home_run or alarms_due
        if busy or self.homing.state in (DRIVE, CHARGE) or not self._site.empty():
            self._idle_step = False
            return float(self.args.tick)
        dt = float(self.args.idle_tick)
        if self.homing.state == WAIT:
            dt = min(dt, self.homing.retry_at - self.backend.time)
        upcoming = self.scheduler.next_due(self.now(), timedelta(seconds=dt))
        if upcoming is not None:
            # land just past the occurrence: it is due at its time, not a step later
            dt = min(dt, (upcoming - self.now()).total_seconds() + 0.01)
        dt = max(float(self.args.tick), dt)
        self._idle_step = dt > self.args.tick  # idle steps land on occurrences: plan each
        return dt

    def _step(self) -> None:
        self._count_state_time()
        self._site_messages()
        if self.backend.time >= self._next_plan or self._idle_step:
            self._next_plan = self.backend.time + PLAN_EVERY_S
            for run in self.scheduler.plan(self.now()):
                self._event(
                    "round_" + run["outcome"],
                    round=run["round"],
                    scheduled=run["scheduled"],
                    reason=run["skipped"],
                )
        self._alarms_step()
        if self.active is None and self.background is not None:
            if not self.background.executive.paused:
                self.background.executive.tick()
                done = self.background.executive.outcome()
                if done is not None:
                    self._end_round(*done)
        self._homing_step()
        self._dispatch()
        self._publish_status()
        if self._dirty or self.backend.time >= self._next_save or self._new_deliveries():
            self.save()

    def _new_deliveries(self) -> bool:
        """The webhook's thread logged a delivery since the last save: save it soon, or a
        restart sends the alert again."""
        return self.webhook is not None and len(self.webhook.log) != self._saved_deliveries

    def _count_state_time(self) -> None:
        t = self.backend.time
        state = self._doing().split(":")[0]
        self.state_seconds[state] = round(self.state_seconds.get(state, 0.0) + t - self._last_t, 3)
        self._last_t = t

    def _doing(self) -> str:
        if getattr(self, "homing", None) is None:
            return super()._doing()
        if self.active is not None:
            return super()._doing()
        if self.background is not None and self.round is not None:
            skill = self.background.executive.ctx.active_skill or "-"
            return f"round {self.round['round']}: {skill}"
        prefix = "lockdown, " if self.lockdown.active else ""
        if self.homing.intervention_needed:
            return f"{prefix}intervention_needed: {self.homing.state}"
        if self.homing.state == HOME:
            return f"{prefix}home: {'charging' if self.dock_goal else 'docked'}"
        if self.homing.state != IDLE:
            return f"{prefix}going home: {self.homing.state}"
        return f"{prefix}idle" if prefix else "idle"

    # -- alarms -----------------------------------------------------------------------------------
    def _alarms_step(self) -> None:
        oldest = self.alarm_queue.oldest()
        due = oldest is not None and self.backend.time - oldest >= GATHER_S
        if self.active is None and due and not self.lockdown.active:
            alarm = self.alarm_queue.pop()
            if alarm is not None:
                self._stop_homing("alarm")
                self._start_alarm(alarm)
        if self.active is not None:
            self.active.executive.tick()
            if self.active.executive.outcome() is not None:
                self._finish_alarm()

    def _finish_alarm(self) -> None:
        record = self.active.alarm.record if self.active and self.active.alarm else {}
        super()._finish_alarm()
        if record.get("outcome") == "confirmed":
            self._alert(
                "alarm_confirmed",
                f"gas alarm of {record['detector']} confirmed "
                f"(measured {record['measured_level']})",
                detector=record["detector"],
                level=record["level"],
            )
            rule = rule_fires(self.schedule.lockdown_rules, "confirmed", record.get("level"))
            if rule is not None:
                self.order_lockdown(
                    "rule",
                    "schedule",
                    f"confirmed gas alarm of {record['detector']} at {record['level']} "
                    f">= {rule.level_at_least:g}",
                )
        if self.background is None and not self.homing.active:
            self.homing.go("after_alarm", 1.0, self.backend.time)

    # -- rounds -----------------------------------------------------------------------------------
    def _dispatch(self) -> None:
        blockers: dict[str, str | None] = {}
        if self.lockdown.active:
            blockers["*"] = "lockdown"
        elif self.homing.intervention_needed:
            blockers["*"] = "intervention_needed"
        elif self.active is not None or len(self.alarm_queue):
            blockers["*"] = "alarm"
        elif self.background is not None or self.home_run is not None:
            blockers["*"] = "busy: a round or the drive home is under way"
        elif self.homing.state == WAIT:
            blockers["*"] = "returning_home: retrying after a failure"
        battery = _battery(self.backend.snapshot, 1.0)
        for rnd in self.schedule.rounds:
            if battery < rnd.battery_min:
                blockers[rnd.name] = f"battery below {rnd.battery_min:.2f}: charging first"
        if not self.scheduler.pending():
            return
        run = self.scheduler.next_run(self.now(), blockers)
        if run is not None:
            self._start_round(run)

    def _start_round(self, run: dict[str, Any]) -> None:
        rnd = self.schedule.round(run["round"])
        assert rnd is not None
        try:
            compiled = compile_mission(str(rnd.mission), rnd.params)
        except MissionError as exc:
            self.scheduler.finish(run, self.now(), FAILURE)
            run["skipped"] = str(exc).splitlines()[0]
            self._round_failed(rnd.name, run["skipped"])
            return
        self._stop_homing("round")
        directory = self._round_folder(run)
        self.scheduler.start(run, self.now())
        self.round = run
        self.save()  # before the robot moves: a restart must know this run started
        self.background = self._start(compiled, directory, None)
        self._event("round_started", round=rnd.name, id=run["id"], scheduled=run["scheduled"])

    def _round_folder(self, run: dict[str, Any]) -> Path:
        return self.report_dir / f"round-{run['id']:03d}-{run['round']}"

    def _end_round(self, status: str, reason: str | None) -> None:
        assert self.background is not None and self.round is not None
        self._end_run(self.background, status, reason)
        run, self.round, self.background = self.round, None, None
        self.scheduler.finish(run, self.now(), status)
        run["report"] = self.runs[-1]["report"]
        if reason:
            run["reason"] = reason
        self._event("round_ended", round=run["round"], id=run["id"], status=status)
        if status == "SUCCESS":
            self.round_failures[run["round"]] = 0
        else:
            self._round_failed(run["round"], reason or status)
        self.homing.go("round_done", 1.0, self.backend.time)

    def _round_failed(self, name: str, why: str) -> None:
        n = self.round_failures.get(name, 0) + 1
        self.round_failures[name] = n
        if n == ROUND_FAILURES_ALERT:
            self._alert("repeated_failures", f"round {name} failed {n} times in a row: {why}")

    # -- going home -------------------------------------------------------------------------------
    def _homing_step(self) -> None:
        h, t = self.homing, self.backend.time
        if self.home_run is not None:
            self.home_run.executive.tick()
            done = self.home_run.executive.outcome()
            if done is not None:
                self._end_drive(*done)
            return
        if self.active is not None or self.background is not None:
            return
        if h.state == DRIVE or h.due(t):
            self._start_drive()
        elif h.state in (CHARGE, HOME):
            self._watch_dock()

    def _start_drive(self) -> None:
        self.counter += 1
        directory = self.report_dir / f"home-{self.counter:03d}"
        self.home_run = self._start_quiet(self.home_compiled, directory)
        self._event("home_driving", reason=self.homing.reason, attempt=self.homing.failures + 1)

    def _start_quiet(self, compiled: CompiledMission, directory: Path) -> ActiveRun:
        """A run without the control plane: the watcher's own status stays on show."""
        stack = ExitStack()
        context = new_context(self.backend, directory, compiled, stack)
        executive = Executive(compiled, self.backend, context, self.args.tick, None, None)
        executive.setup()
        executive.begin()
        return ActiveRun(executive, directory, None, stack)

    def _publish_status(self) -> None:
        """While no round or alarm response publishes its own, the watcher's status goes on
        ``mission/status`` each second: monitors and the console show lockdown, home and
        intervention_needed."""
        if self.background is not None or self.active is not None:
            return
        if self.backend.time - self._status_t >= 1.0:
            self._status_t = self.backend.time
            self.control.publish_status(self.status_record())

    def _end_drive(self, status: str, reason: str | None) -> None:
        assert self.home_run is not None
        self._end_run(self.home_run, status, reason)
        self.home_run = None
        dock = (self.backend.info or {}).get("dock")
        if status != "SUCCESS":
            self._home_failed(f"drive: {reason or status}")
        elif not at_dock(self.backend.snapshot, dock):
            self._home_failed("drive ended away from the dock")
        else:
            self._send_dock()

    def _send_dock(self) -> None:
        try:
            goal_id, rejection = self.backend.send_goal("dock", {"until": self.homing.charge_to})
        except TransportError as exc:
            self._home_failed(f"dock: {exc}")
            return
        if rejection is not None:
            self._home_failed(f"dock refused: {rejection}")
            return
        self.dock_goal = goal_id
        if self.homing.state != HOME:
            self.homing.state = CHARGE

    def _watch_dock(self) -> None:
        h, snap = self.homing, self.backend.snapshot
        dock = (self.backend.info or {}).get("dock")
        on_dock = at_dock(snap, dock)
        if h.state == CHARGE and on_dock and snap.get("charging"):
            self._home_verified()
        if self.dock_goal is not None:
            status = self.backend.goal_status(self.dock_goal)
            state = status["status"] if status is not None else None
            if status is None or state in protocol.TERMINAL_STATES:
                self.dock_goal = None
                full = _battery(snap, 0.0) >= h.charge_to - 0.01
                if h.state == CHARGE and state == protocol.SUCCEEDED and on_dock:
                    self._home_verified()  # already full: the dock took it and said so
                elif h.state == CHARGE:
                    self._home_failed(f"dock: {state or 'goal lost'}")
                elif not full and state != protocol.SUCCEEDED:
                    self._event("dock_ended", status=state)
        elif h.state == HOME:
            if not on_dock:
                self._event("left_dock")
                h.go("left_dock", 1.0, self.backend.time)
            elif _battery(snap, 1.0) < h.charge_to - 0.05:
                self._send_dock()  # top up: the robot stays charged while it waits

    def _home_verified(self) -> None:
        cleared = self.homing.verified()
        detail: dict[str, Any] = {"reason": self.homing.reason}
        ordered = self.homing.reason == "lockdown"  # not a drive after a restart
        if ordered and self.lockdown.active and self.lockdown.since_t is not None:
            detail["since_lockdown_s"] = round(self.backend.time - self.lockdown.since_t, 3)
        self._event("home_verified", **detail)
        if cleared:
            self._event("intervention_cleared")

    def _home_failed(self, why: str) -> None:
        self.dock_goal = None
        newly = self.homing.failed(self.backend.time, why)
        self._event("home_failed", why=why, failures=self.homing.failures)
        if newly:
            self._event("intervention_needed", failures=self.homing.failures, why=why)
            self._alert(
                "intervention_needed",
                f"the robot could not get home {self.homing.failures} times ({why}); "
                "it keeps trying",
                failures=self.homing.failures,
            )

    def _stop_homing(self, why: str) -> None:
        if self.home_run is not None:
            self.home_run.executive.halt()
            self._end_run(self.home_run, CANCELLED, why)
            self.home_run = None
        if self.dock_goal is not None:
            try:
                self.backend.cancel_goal("dock", self.dock_goal)
            except TransportError:
                pass  # the backend is gone: the loop notices and ends
            self.dock_goal = None
        if self.homing.state != IDLE:
            self.homing.stop()

    # -- lockdown ---------------------------------------------------------------------------------
    def order_lockdown(self, source: str, by: str, reason: str) -> bool:
        if not self.lockdown.order(source, by, reason, iso(self.now()), self.backend.time):
            return False
        self._event("lockdown", source=source, by=by, reason=reason)
        self._alert("lockdown", f"lockdown ordered by {by} ({source}): {reason}", source=source)
        self.save()  # the order first: whatever stopping the runs meets, a restart keeps it
        if self.active is not None and self.active.alarm is not None:
            alarm: Alarm = self.active.alarm
            self.active.executive.halt()
            self._end_run(self.active, CANCELLED, "lockdown")
            self.active = None
            self.alarm_queue.done(alarm)
            self.alarm_queue.push(alarm)  # it waits for the release
            self._publish_alarm(alarm.record, "queued")
        if self.background is not None and self.round is not None:
            self.background.executive.halt()
            self._end_round(CANCELLED, "lockdown")
        self._stop_homing("lockdown")
        self.homing.go("lockdown", 1.0, self.backend.time)
        self.save()
        return True

    def release(self, by: str) -> bool:
        if not self.lockdown.release():
            return False
        self._event("released", by=by)
        self.save()
        return True

    def _site_messages(self) -> None:
        while True:
            try:
                message = self._site.get_nowait()
            except queue.Empty:
                return
            if not site_message_applies(message, self.args.robot):
                continue
            by = str(message.get("by") or "platform")[:200]
            self._audit_command("site_lockdown", message)
            if message.get("lockdown") is True:
                self.order_lockdown("platform", by, str(message.get("reason", "platform order")))
            elif message.get("lockdown") is False:
                self.release(by)

    # -- commands and status ----------------------------------------------------------------------
    def _apply_commands(self) -> None:
        for name, query, request in self.control.pending():
            by = self._audit_command(name, request)
            if name == "cancel":
                self.request_cancel()
                self.control.answer(query, {"ok": True, "state": "cancelling", "mission": "watch"})
            elif name == "status":
                self.control.answer(query, self.status_record())
            elif name == "lockdown":
                reason = str(request.get("reason") or "operator order")[:500]
                fresh = self.order_lockdown("operator", by, reason)
                self.control.answer(
                    query, {"ok": fresh, "already": not fresh, **self.lockdown.to_record()}
                )
            elif name == "release":
                self.control.answer(query, {"ok": self.release(by), "lockdown": False})
            elif name == "alerts":
                self.control.answer(
                    query, {"alerts": self.alerts.items, "open": len(self.alerts.open())}
                )
            elif name == "acknowledge":
                self._acknowledge(query, request, by)
            elif self.background is not None and self.active is None:
                self.background.executive.handle_command(name, query, request)
            elif name != "heartbeat":
                self.control.refuse(
                    query, f"eva watch: '{name}' is not possible now ({self._doing()})"
                )

    def _acknowledge(self, query: zenoh.Query, request: dict[str, Any], by: str) -> None:
        wanted = request.get("id")
        if wanted is not None and (isinstance(wanted, bool) or not isinstance(wanted, int)):
            self.control.refuse(query, "acknowledge: id must be an alert number")
            return
        try:
            done = self.alerts.acknowledge(wanted, by, iso(self.now()))
        except KeyError:
            self.control.refuse(query, f"acknowledge: there is no alert {wanted}")
            return
        self._event("acknowledged", ids=done, by=by)
        # ok=false when nothing was open: the order changed nothing (eva alerts exits 1)
        self.control.answer(query, {"ok": bool(done), "acknowledged": done})

    def status_record(self) -> dict[str, Any]:
        record = super().status_record()
        record.update(
            {
                "clock": iso(self.now()),
                "lockdown": self.lockdown.to_record(),
                "home": self.homing.to_record(),
                "intervention_needed": self.homing.intervention_needed,
                "alerts_open": len(self.alerts.open()),
                "round": self.round,
                "queued_rounds": [
                    {"round": r["round"], "scheduled": r["scheduled"], "delayed": r["delayed"]}
                    for r in self.scheduler.pending()
                ],
                "battery": self.backend.snapshot.get("battery"),
            }
        )
        return record

    def _shutdown(self, status: str) -> None:
        if self.background is not None and self.round is not None:
            self.background.executive.halt()
            self._end_round(CANCELLED, "watch_ended")
        if self.home_run is not None:
            self.home_run.executive.halt()
            self._end_run(self.home_run, CANCELLED, "watch_ended")
            self.home_run = None
            self.homing.state = DRIVE  # a restart drives home again
        super()._shutdown(status)
        if status == FAILURE:  # nobody would hear of it otherwise: the robot is unattended
            lost = next((e for e in reversed(self.events) if e["type"] == "backend_lost"), None)
            why = lost["detail"].get("message", "") if lost else ""
            self._alert("watch_failed", f"eva watch stopped: the backend was lost ({why})")
        self._event("watch_stopped", status=status)
        self.save()

    def record(self, status: str) -> dict[str, Any]:
        record = super().record(status)
        record.update(
            {
                "clock": iso(self.now()),
                "schedule": self.scheduler.runs,
                "lockdown": self.lockdown.to_record(),
                "home": self.homing.to_record(),
                "alerts": self.alerts.items,
                "webhook": self.webhook.log if self.webhook is not None else None,
                "state_seconds": self.state_seconds,
                "state_file": str(self.state_path),
            }
        )
        return record


def _battery(snapshot: Snapshot, default: float) -> float:
    """The snapshot's battery level; ``default`` when it has none (no battery)."""
    level = snapshot.get("battery")
    return default if level is None else float(level)


def _read_journal(path: Path) -> list[dict[str, Any]]:
    """The events of the earlier runs of this watch (a torn last line is dropped)."""
    events: list[dict[str, Any]] = []
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        return events
    for line in lines:
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            continue  # the line a SIGKILL cut short
    return events
