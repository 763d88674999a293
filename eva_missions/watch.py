"""``eva watch``: a background mission (a patrol) plus missions the platform's detectors trigger.

One loop owns the backend clock. Each tick it reads the mounted detectors
(``eva/site/gas/*``), feeds the debouncers, and queues alarms (one per detector at a
time, highest level first). When an alarm is due, the background mission is suspended
in place (its goals are cancelled and the robot stops), the triggered mission is
compiled with the alarm as its ``alarm`` parameter and run to its end, and the
background mission resumes where it was. ``DIR/watch.json`` records every alarm
(``detector``, ``raised_at``, ``level``, ``outcome``, ``measured_level``,
``response_time_s``) and each mission run has its own report directory.

With ``--schedule`` the background is a schedule's rounds instead of one mission (see
:mod:`eva_missions.schedule`), and the watcher runs unattended: between rounds the robot
goes home and charges (:mod:`eva_missions.homing`: verified, retried,
``intervention_needed``), a lockdown stops everything and holds the robot home
(:mod:`eva_missions.lockdown`), alerts are kept until acknowledged
(:mod:`eva_missions.alerts`) and everything that must survive a SIGKILL is in the state
file (:mod:`eva_missions.watch_state`). Every operator command is journaled with who sent
it in ``DIR/audit.jsonl``.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import threading
from collections.abc import Mapping
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from eva_missions import protocol
from eva_missions.alarms import (
    Alarm,
    AlarmQueue,
    DetectorFeed,
    DetectorWatch,
    triggers_of,
)
from eva_missions.backend import Backend
from eva_missions.context import ReportSections
from eva_missions.control import ControlServer
from eva_missions.executive import CANCELLED, FAILURE, Executive
from eva_missions.exit_status import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK
from eva_missions.language.compiler import CompiledMission, compile_mission
from eva_missions.language.errors import MissionError
from eva_missions.nodes.suspend import resume_tree, suspend_tree
from eva_missions.progress import WatchProgress, finish_line
from eva_missions.runner import (
    InputError,
    check_backend_arguments,
    connect_backend,
    new_context,
    prepare_report_dir,
    write_run_report,
)
from eva_missions.signals import cancel_on_signals, restore_signals
from eva_missions.transport.errors import TransportError

OUTCOMES = ("confirmed", "dismissed")
IDLE_TICK_MAX_S = 4.0  # below the backend's 5 s retention of ended goals in its snapshots
GATHER_S = 1.5  # backend seconds an alarm waits for others raised with it (a storm)


@dataclass
class TriggeredMission:
    path: str
    compiled: CompiledMission  # compiled once with defaults, to validate it up front


@dataclass
class ActiveRun:
    executive: Executive
    directory: Path
    alarm: Alarm | None
    stack: ExitStack


class Watcher:
    def __init__(
        self,
        args: argparse.Namespace,
        params: dict[str, Any],
        background: CompiledMission | None,
        triggered: list[TriggeredMission],
        session: Any,
        backend: Backend,
        report_dir: Path,
    ) -> None:
        self.args = args
        self.params = params
        self.background_mission = background
        self.triggered = triggered
        self.session = session
        self.backend = backend
        self.report_dir = report_dir
        self.alarm_queue = AlarmQueue()
        self.watches = [DetectorWatch(triggers_of(t.compiled.mission.triggers)) for t in triggered]
        self.alarms: list[dict[str, Any]] = []
        self.runs: list[dict[str, Any]] = []
        self.events: list[dict[str, Any]] = []
        self.failure: str | None = None  # why the watch ended FAILURE (its last line)
        self.detectors = DetectorFeed(self.watches)
        self._cancel = threading.Event()
        self.control = ControlServer(session, args.robot)
        self._alarm_pub = session.declare_publisher(backend.keys.mission("alarm"))
        self._subscriber = session.declare_subscriber(
            protocol.SITE_GAS_ALL,
            lambda s: self.detectors.put(protocol.decode(s.payload.to_bytes())),
        )
        self.progress = WatchProgress.for_stream(sys.stderr)
        self.background: ActiveRun | None = None
        self.background_done = False
        self.active: ActiveRun | None = None

    def close(self) -> None:
        self._subscriber.undeclare()
        self._alarm_pub.undeclare()
        self.control.close()

    def request_cancel(self) -> None:
        self._cancel.set()

    # -- the loop -----------------------------------------------------------------------------
    def run(self, duration_s: float | None) -> str:
        start = self.backend.time
        if self.background_mission is not None:
            self.background = self._start(
                self.background_mission, self.report_dir / "background", None
            )
        status = "SUCCESS"
        while True:
            if self._cancel.is_set():
                status = CANCELLED
                break
            if duration_s is not None and self.backend.time - start >= duration_s:
                break
            if self._finished() and duration_s is None:
                break
            self._apply_commands()
            dt = self._tick_dt()
            if duration_s is not None:
                dt = max(self.args.tick, min(dt, start + duration_s - self.backend.time))
            try:
                self.backend.advance(dt)
            except TransportError as exc:
                self._event("backend_lost", message=str(exc))
                self.failure = "backend_lost"  # for the last line, beside watch.json's events
                status = FAILURE
                break
            self._read_detectors()
            self._step()
            if self.progress is not None:
                self.progress(
                    self.backend.time, self._doing(), len(self.alarms), len(self.alarm_queue)
                )
        self._shutdown(status)
        return status

    def finish_outputs(self) -> None:
        """Before watch.json is written: what the record must hold is settled."""

    def _finished(self) -> bool:
        """Nothing left to do (the background mission ended, no alarm pending)."""
        return self.background_done and self.active is None and not len(self.alarm_queue)

    def _tick_dt(self) -> float:
        """Backend seconds to advance this tick."""
        return float(self.args.tick)

    def _apply_commands(self) -> None:
        """Operator commands: cancel and status are the watcher's; the rest go to the
        background mission, while no alarm is being handled."""
        for name, query, request in self.control.pending():
            if name == "cancel":
                self.request_cancel()
                self.control.answer(query, {"ok": True, "state": "cancelling", "mission": "watch"})
            elif name == "status":
                self.control.answer(query, self.status_record())
            elif self.background is not None and not self.background_done and self.active is None:
                self.background.executive.handle_command(name, query, request)
            elif name != "heartbeat":
                self.control.refuse(
                    query, f"eva watch: '{name}' is not possible now ({self._doing()})"
                )

    def status_record(self) -> dict[str, Any]:
        background = self.background.executive.status_record() if self.background else None
        return {
            "mission": "watch",
            "state": self._doing(),
            "t": self.backend.time,
            "alarms": len(self.alarms),
            "queued": len(self.alarm_queue),
            "background": background,
        }

    def _doing(self) -> str:
        if self.active is not None and self.active.alarm is not None:
            skill = self.active.executive.ctx.active_skill or "-"
            return f"alarm {self.active.alarm.detector}: {skill}"
        if self.background is not None and not self.background_done:
            return f"background: {self.background.executive.ctx.active_skill or '-'}"
        return "idle"

    def _step(self) -> None:
        oldest = self.alarm_queue.oldest()
        # alarms raised within GATHER_S of each other are served by level, not by arrival
        if self.active is None and oldest is not None and self.backend.time - oldest >= GATHER_S:
            alarm = self.alarm_queue.pop()
            if alarm is not None:
                self._start_alarm(alarm)
        if self.active is not None:
            self.active.executive.tick()
            if self.active.executive.outcome() is not None:
                self._finish_alarm()
            return
        if self.background is not None and not self.background_done:
            if self.background.executive.paused:
                self.background.executive.hold()
                return
            self.background.executive.tick()
            done = self.background.executive.outcome()
            if done is not None:
                self._end_run(self.background, *done)
                self.background_done = True

    # -- detectors ------------------------------------------------------------------------------
    def _read_detectors(self) -> None:
        raised, silent = self.detectors.read(self.backend.time)
        for alarm in raised:
            self._raise(alarm)
        for detector in silent:
            self._event("detector_silent", detector=detector)

    def _raise(self, alarm: Alarm) -> None:
        accepted = self.alarm_queue.push(alarm)
        self._event(
            "alarm_raised" if accepted else "alarm_deduplicated",
            detector=alarm.detector,
            level=alarm.level,
        )
        if accepted:
            self.alarms.append(alarm.open_record(self.triggered[alarm.trigger].path))
            self._stamp_alarm(alarm.record)
            self._publish_alarm(alarm.record, "queued")

    def _stamp_alarm(self, record: dict[str, Any]) -> None:
        """Add to a new alarm's record what this kind of watch knows (its clock)."""

    def _publish_alarm(self, record: dict[str, Any], state: str) -> None:
        self._alarm_pub.put(protocol.encode({**record, "state": state}))

    # -- runs -------------------------------------------------------------------------
    def _start(self, compiled: CompiledMission, directory: Path, alarm: Alarm | None) -> ActiveRun:
        stack = ExitStack()
        context = new_context(self.backend, directory, compiled, stack)
        # An alarm response publishes its tree and status on the control keys too (the
        # monitor and the console follow it), but the watcher keeps its commands.
        executive = Executive(compiled, self.backend, context, self.args.tick, None, self.control)
        executive.setup()
        executive.begin()
        return ActiveRun(executive, directory, alarm, stack)

    def _start_alarm(self, alarm: Alarm) -> None:
        mission = self.triggered[alarm.trigger]
        n = len(self.runs) + 1
        directory = self.report_dir / f"alarm-{n:02d}-{alarm.detector}"
        try:
            compiled = compile_mission(
                mission.path, {**self._own_params(mission), "alarm": alarm.params()}
            )
        except MissionError as exc:
            alarm.record["outcome"] = "failed"
            self._event("alarm_failed", detector=alarm.detector, message=str(exc).splitlines()[0])
            self.alarm_queue.done(alarm)
            return
        if self.background is not None and not self.background_done:
            suspend_tree(self.background.executive.tree.root)
            self.background.executive.ctx.record(
                "preempted", None, by=compiled.mission.name, detector=alarm.detector
            )
            self.background.executive.halt_motion()
        self._event("alarm_handling", detector=alarm.detector, mission=compiled.mission.name)
        self._publish_alarm(alarm.record, "handling")
        self.active = self._start(compiled, directory, alarm)

    def _own_params(self, mission: TriggeredMission) -> dict[str, Any]:
        declared = mission.compiled.mission.params
        return {k: v for k, v in self.params.items() if k in declared and k != "alarm"}

    def _finish_alarm(self) -> None:
        run = self.active
        assert run is not None and run.alarm is not None
        status, reason = run.executive.outcome() or (FAILURE, None)
        alarm = run.alarm
        record = close_alarm_record(run, status, self.report_dir)  # first: the report has it
        self._end_run(run, status, reason)
        self._event("alarm_closed", detector=alarm.detector, outcome=record["outcome"])
        self._publish_alarm(record, "closed")
        self.alarm_queue.done(alarm)
        self.active = None
        if self.background is not None and not self.background_done:
            resume_after_alarm(self.background.executive, alarm.detector)

    def _end_run(self, run: ActiveRun, status: str, reason: str | None) -> None:
        self.runs.append(end_run(run, status, reason, self.backend, self.report_dir))

    def _shutdown(self, status: str) -> None:
        if self.active is not None:
            self.active.executive.halt()
            cut_alarm_record(self.active, self.report_dir)  # first: the report holds it
            self._end_run(self.active, CANCELLED, "watch_ended")
            self.active = None
        if self.background is not None and not self.background_done:
            self.background.executive.halt()
            self._end_run(self.background, CANCELLED, "watch_ended")
            self.background_done = True

    def _event(self, type_: str, **detail: Any) -> None:
        self.events.append({"t": round(self.backend.time, 3), "type": type_, "detail": detail})

    def record(self, status: str) -> dict[str, Any]:
        return {
            "status": status,
            "sim_time_s": self.backend.time,
            "alarms": self.alarms,
            "runs": self.runs,
            "events": self.events,
        }


def end_run(
    run: ActiveRun,
    status: str,
    reason: str | None,
    backend: Backend,
    report_dir: Path,
    robot: str | None = None,
) -> dict[str, Any]:
    """Finish a run, write its report (with its alarm's record), and say what it was."""
    result = run.executive.finish(status, reason)
    # An alarm response's report holds its alarm's record (closed before this: its outcome)
    alarm: ReportSections = {} if run.alarm is None else {"alarm": run.alarm.record}
    write_run_report(
        run.executive.compiled, result, run.executive.ctx, backend, run.directory, alarm
    )
    run.stack.close()
    entry: dict[str, Any] = {
        "mission": run.executive.compiled.mission.name,
        "status": status,
        "reason": reason,
        "report": str(run.directory.relative_to(report_dir)),
    }
    if robot is not None:
        entry["robot"] = robot
    return entry


def cut_alarm_record(run: ActiveRun, report_dir: Path) -> None:
    """An alarm response the watch's end cut off: ``failed``, and where its report is."""
    if run.alarm is not None:
        record = run.alarm.record
        record["outcome"] = record["outcome"] or "failed"
        record["report"] = str(run.directory.relative_to(report_dir))


def close_alarm_record(run: ActiveRun, status: str, report_dir: Path) -> dict[str, Any]:
    """Fill the alarm's record from its response run: outcome, measured level, response
    time (raised to the first independent gas sample), report folder."""
    assert run.alarm is not None
    record = run.alarm.record
    ctx = run.executive.ctx
    outcome = ctx.blackboard.get("outcome")
    record["outcome"] = outcome if status == "SUCCESS" and outcome in OUTCOMES else "failed"
    checks = [e for e in ctx.events if e["type"] == "gas_check"]
    if checks:
        record["measured_level"] = checks[-1]["detail"].get("mean")
    first = next((e for e in ctx.events if e["type"] == "gas_first_sample"), None)
    if first is not None:
        record["response_time_s"] = round(first["t"] - run.alarm.raised_at, 3)
    record["report"] = str(run.directory.relative_to(report_dir))
    return record


# Options that set up unattended operation: without --schedule they would do nothing.
SCHEDULE_ONLY = ("state", "clock_start", "webhook", "idle_tick")
IDLE_TICK_S = 2.0  # --idle-tick's default


def watch_command(args: argparse.Namespace, params: dict[str, Any]) -> int:
    given = [o for o in SCHEDULE_ONLY if getattr(args, o, None) is not None]
    if given and getattr(args, "schedule", None) is None:
        option = "--" + given[0].replace("_", "-")
        print(f"eva watch: {option} goes with --schedule (unattended rounds)", file=sys.stderr)
        return EXIT_BAD_INPUT
    if getattr(args, "robots", None) is not None:
        from eva_missions.fleet import fleet_command

        return fleet_command(args, params)
    schedule_path = getattr(args, "schedule", None)
    try:
        background, triggered = load_missions(args.files, params, schedule_path is not None)
        check_backend_arguments(args, "watch")
        unattended = _unattended_inputs(args) if schedule_path else None
    except (MissionError, InputError) as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    report_dir = Path(args.report)
    try:
        prepare_report_dir(report_dir, "watch")
    except InputError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with ExitStack() as stack:
            session, backend = connect_backend(args, report_dir, stack, "watch")
            watcher: Watcher
            if unattended is not None:
                from eva_missions.unattended import UnattendedWatcher

                watcher = UnattendedWatcher(
                    args, params, triggered, session, backend, report_dir, *unattended
                )
            else:
                watcher = Watcher(args, params, background, triggered, session, backend, report_dir)
            stack.callback(watcher.close)
            previous = cancel_on_signals(watcher.request_cancel)
            try:
                status = watcher.run(args.duration)
            finally:
                restore_signals(previous)
            report_dir.mkdir(parents=True, exist_ok=True)
            watcher.finish_outputs()
            (report_dir / "watch.json").write_text(
                json.dumps(watcher.record(status), indent=1, default=str)
            )
    except InputError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    why = f" ({watcher.failure})" if status == FAILURE and watcher.failure else ""
    finish_line(
        sys.stderr,
        f"watch: {status}{why}, {alarm_tally(watcher.alarms)}, report in {report_dir}/watch.json",
    )
    if status == CANCELLED:
        return EXIT_INTERRUPTED
    return EXIT_OK if status != FAILURE else EXIT_FAILURE


def _unattended_inputs(args: argparse.Namespace) -> tuple[Any, Path, Any, Any]:
    """The schedule, the state file, its saved state and the webhook (``--schedule``)."""
    from eva_missions.alerts import Webhook
    from eva_missions.schedule import load_schedule
    from eva_missions.watch_state import StateError, load_state

    if args.idle_tick is None:
        args.idle_tick = IDLE_TICK_S
    if not args.tick <= args.idle_tick <= IDLE_TICK_MAX_S:
        raise InputError(
            f"eva watch: --idle-tick must be between --tick ({args.tick:g}) and "
            f"{IDLE_TICK_MAX_S:g} s"
        )
    schedule = load_schedule(args.schedule)
    problems = [p for p in map(_round_problem, schedule.rounds) if p]
    if problems:  # every round's, as a mission file's errors are all reported
        raise InputError("\n".join(problems))
    state_path = Path(args.state) if args.state else Path(args.report) / "watch-state.json"
    if args.state:  # (the report folder, the default's, is made later)
        _check_state_path(state_path)
    try:
        saved = load_state(state_path)
    except StateError as exc:
        raise InputError(f"eva watch: --state {exc}") from None
    try:
        webhook = Webhook(args.webhook) if args.webhook else None
    except ValueError as exc:
        raise InputError(f"eva watch: {exc}") from None
    return schedule, state_path, saved, webhook


def _round_problem(rnd: Any) -> str | None:
    """Why a round's mission does not compile with its parameters, at the place to fix:
    the parameter's value in the schedule when the mission refuses one, else the round."""
    try:
        compile_mission(str(rnd.mission), rnd.params)
    except MissionError as exc:
        message = exc.diagnostics[0].message
        refused = re.match(r"--param (\w+): (.*)", message)
        if refused and refused.group(1) in rnd.param_where:
            name, why = refused.groups()
            return f"{rnd.param_where[name]}: round '{rnd.name}': params.{name}: {why}"
        return f"{rnd.where}: round '{rnd.name}': {str(exc).splitlines()[0]}"
    return None


def _check_state_path(path: Path) -> None:
    """InputError unless the watch state can be written at ``path``: found out at the
    first save, the robot would already be driving home."""
    import os

    folder = path.parent
    if path.is_dir():
        raise InputError(f"eva watch: --state {path}: a folder, not a file")
    if not folder.is_dir():
        raise InputError(f"eva watch: --state {path}: the folder {folder} does not exist")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise InputError(f"eva watch: --state {path}: cannot write in the folder {folder}")


def resume_after_alarm(executive: Executive, detector: str) -> None:
    """The background mission an alarm suspended goes on, unless an operator paused it
    meanwhile: it then stays suspended (its timers stopped) until ``eva resume``."""
    if executive.paused:
        executive.ctx.record("alarm_ended_while_paused", None, detector=detector)
        return
    resume_tree(executive.tree.root)
    executive.ctx.record("resumed_after_alarm", None, detector=detector)


def alarm_tally(alarms: list[dict[str, Any]]) -> str:
    """``N alarm(s), M handled`` for the last line, and how many failed: a failed response
    (the robot never measured) is not a handled alarm."""
    handled = sum(1 for a in alarms if a["outcome"] in OUTCOMES)
    failed = sum(1 for a in alarms if a["outcome"] == "failed")
    return f"{len(alarms)} alarm(s), {handled} handled" + (f", {failed} failed" if failed else "")


def load_missions(
    files: list[str],
    params: dict[str, Any],
    scheduled: bool = False,
    given_as: Mapping[str, str] | None = None,
) -> tuple[CompiledMission | None, list[TriggeredMission]]:
    """The background mission (None without one) and the triggered missions of ``files``,
    compiled with ``params``; ``given_as``: how a parameter was spelled on the command
    line where that differs (a fleet's ``ROBOT:NAME``), for the refusal of an unknown one."""
    background: CompiledMission | None = None
    triggered: list[TriggeredMission] = []
    declared: set[str] = set()
    for file in files:
        probe = compile_mission(file, {})
        declared.update(probe.mission.params)
        own = {k: v for k, v in params.items() if k in probe.mission.params}
        if probe.mission.triggers:  # checked as the compiler read them (each at its field)
            # and with the --param values it will run with: a bad one found when an
            # alarm comes would drop that alarm (without any, the probe was that check)
            if own:
                compile_mission(file, own)
            triggered.append(TriggeredMission(file, probe))
        elif scheduled:
            raise InputError(
                f"eva watch: {file}: a mission without triggers next to --schedule "
                "(scheduled missions are the schedule's rounds)"
            )
        elif background is not None:
            raise InputError(
                f"eva watch: {file}: a second mission without triggers "
                "(there is one background mission)"
            )
        else:
            background = compile_mission(file, own)
    if not triggered and not scheduled:
        raise InputError("eva watch: none of the files has a 'triggers' section")
    unknown = sorted(set(params) - declared)
    if unknown:  # eva run refuses it too: a typo must not pass for a setting
        known = ", ".join(sorted(declared - {"alarm"})) or "none"
        given = (given_as or {}).get(unknown[0], unknown[0])
        raise InputError(
            f"eva watch: --param {given}: none of the missions has a parameter "
            f"'{unknown[0]}' (their parameters: {known})"
        )
    return background, triggered
