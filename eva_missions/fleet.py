"""``eva watch --robots a,b,c``: one background mission per robot, and each alarm answered
by the robot that can be there soonest (:mod:`eva_missions.dispatch`).

One loop drives the whole fleet. Each tick it lets backend time pass on every robot
whose backend is alive (a robot whose backend disappears is *lost*: its runs end with
``backend_lost``), reads the mounted detectors (one set of debouncers for the platform,
as for one robot), dispatches due alarms, and ticks each robot's executive: its alarm
response if it has one, else its background mission.

Answering suspends the robot's background mission in place (its goals cancelled) and
runs the triggered mission with the alarm as its ``alarm`` parameter; when it ends the
background resumes. If the responding robot's backend is lost, or a higher alarm takes
the robot, the alarm goes back to the queue at once and the next robot is chosen (each
move is a ``reassignments`` entry). ``DIR/watch.json`` records, per alarm, the robot,
why it was chosen (every candidate with its state, path length and ETA) and each
reassignment; runs are in ``DIR/<robot>/background`` and ``DIR/alarm-NN-<detector>``.

Operator commands reach each robot on its own control keys (``--robot`` of ``eva
status``, ``pause``, ``monitor``, ``teleop``, ``console``): status is the robot's and
the fleet's; cancel ends the whole watch; the rest go to the robot's background
mission while it is not answering an alarm.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from eva_missions import protocol
from eva_missions.alarms import Alarm, AlarmQueue, DetectorFeed, DetectorWatch, triggers_of
from eva_missions.backend import Backend
from eva_missions.control import ControlServer
from eva_missions.dispatch import (
    Candidate,
    Choice,
    choose,
    may_answer,
    plan_length,
    straight_distance,
)
from eva_missions.executive import CANCELLED, FAILURE, Executive
from eva_missions.exit_status import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK
from eva_missions.language.compiler import CompiledMission, compile_mission
from eva_missions.language.errors import MissionError
from eva_missions.nodes.suspend import suspend_tree
from eva_missions.progress import finish_line
from eva_missions.runner import new_context
from eva_missions.signals import cancel_on_signals, restore_signals
from eva_missions.transport.errors import TransportError
from eva_missions.watch import (
    GATHER_S,
    ActiveRun,
    TriggeredMission,
    alarm_tally,
    close_alarm_record,
    cut_alarm_record,
    end_run,
    resume_after_alarm,
)

# The embedded fleet simulator runs free (several executives cannot share a lockstep
# clock); the fleet loop keeps up with a few robots at this real-time factor.
FLEET_SPEED = 5.0


@dataclass
class RobotSlot:
    """One robot of the fleet: its backend, its control keys and its runs."""

    name: str
    backend: Backend
    control: ControlServer
    background: ActiveRun | None = None
    background_done: bool = False
    active: ActiveRun | None = None  # the alarm response it is running
    lost: bool = False
    alarms_answered: int = 0

    @property
    def state(self) -> str:
        """``lost``, or one of :data:`eva_missions.dispatch.STATES`. A response cut by a
        takeover is withdrawn (``FleetWatcher._hand_on_taken_over``), so ``responding`` comes
        first."""
        if self.lost:
            return "lost"
        if self.active is not None:
            return "responding"
        if self.backend.snapshot.get("teleop"):
            return "taken_over"
        if self.running_background is not None:
            return "paused" if self.running_background.executive.paused else "patrolling"
        return "idle"

    @property
    def running_background(self) -> ActiveRun | None:
        """Its background mission while under way (patrolling or paused), else None."""
        return self.background if not self.background_done else None


@dataclass
class FleetRecord:
    """What ``watch.json`` keeps."""

    alarms: list[dict[str, Any]] = field(default_factory=list)
    runs: list[dict[str, Any]] = field(default_factory=list)
    events: list[dict[str, Any]] = field(default_factory=list)


class FleetWatcher:
    def __init__(
        self,
        args: argparse.Namespace,
        params: dict[str, dict[str, Any]],
        background: dict[str, CompiledMission | None],
        triggered: list[TriggeredMission],
        session: Any,
        backends: dict[str, Backend],
        report_dir: Path,
    ) -> None:
        """``params``: per robot, its parameters (shared ones merged in already);
        ``background``: per robot, its background mission compiled with them."""
        self.args = args
        self.params = params
        self.triggered = triggered
        self.session = session
        self.report_dir = report_dir
        self.background_missions = background
        self.slots = {
            name: RobotSlot(name, backend, ControlServer(session, name))
            for name, backend in backends.items()
        }
        self.alarm_queue = AlarmQueue()
        self.watches = [DetectorWatch(triggers_of(t.compiled.mission.triggers)) for t in triggered]
        self.record = FleetRecord()
        self.detectors = DetectorFeed(self.watches)
        self._cancel = threading.Event()
        self._publishers = {
            name: session.declare_publisher(b.keys.mission("alarm")) for name, b in backends.items()
        }
        self._subscriber = session.declare_subscriber(
            protocol.SITE_GAS_ALL,
            lambda s: self.detectors.put(protocol.decode(s.payload.to_bytes())),
        )

    def close(self) -> None:
        self._subscriber.undeclare()
        for publisher in self._publishers.values():
            publisher.undeclare()
        for slot in self.slots.values():
            slot.control.close()

    def request_cancel(self) -> None:
        self._cancel.set()

    @property
    def time(self) -> float:
        """Backend time: the latest any live robot has reported (when all are lost, the
        last any reported: the record's end was 0.0)."""
        live = [s.backend.time for s in self.slots.values() if not s.lost]
        return max(live or [s.backend.time for s in self.slots.values()], default=0.0)

    def alive(self) -> list[RobotSlot]:
        return [slot for slot in self.slots.values() if not slot.lost]

    # -- the loop -----------------------------------------------------------------------------
    def run(self, duration_s: float | None) -> str:
        start = self.time
        for slot in self.slots.values():
            mission = self.background_missions.get(slot.name)
            if mission is not None:
                slot.background = self._start(
                    slot, mission, self.report_dir / slot.name / "background", None
                )
        status = "SUCCESS"
        while True:
            if self._cancel.is_set():
                status = CANCELLED
                break
            if duration_s is not None and self.time - start >= duration_s:
                break
            if duration_s is None and self._finished():
                break
            self._apply_commands()
            self._advance()
            if not self.alive():
                self._event("fleet_lost", None)
                status = FAILURE
                break
            self._read_detectors()
            self._hand_on_taken_over()
            self._dispatch()
            for slot in self.alive():
                self._step(slot)
        self._shutdown()
        return status

    def _finished(self) -> bool:
        return all(
            s.lost or (s.background_done or s.background is None) and s.active is None
            for s in self.slots.values()
        ) and not len(self.alarm_queue)

    def _advance(self) -> None:
        """Let one tick of backend time pass on every live robot (they share one clock
        in a fleet simulator; real robots' clocks run side by side)."""
        for slot in self.alive():
            try:
                slot.backend.advance(float(self.args.tick))
            except TransportError as exc:
                self._lose(slot, str(exc))

    def _hand_on_taken_over(self) -> None:
        """A responding robot an operator took: its response cannot go on, but the alarm
        still needs an answer, from another robot or from this one once released. Before
        dispatching, so that the robot counts as taken over there."""
        for slot in self.alive():
            if slot.active is not None and slot.backend.snapshot.get("teleop"):
                self._withdraw(slot, f"{slot.name} was taken over by an operator", "taken_over")

    def _step(self, slot: RobotSlot) -> None:
        if slot.active is not None:
            slot.active.executive.tick()
            if slot.active.executive.outcome() is not None:
                self._finish_alarm(slot)
            return
        background = slot.running_background
        if background is not None:
            if background.executive.paused:
                background.executive.hold()
                return
            background.executive.tick()
            done = background.executive.outcome()
            if done is not None:
                self.record.runs.append(
                    end_run(background, *done, slot.backend, self.report_dir, robot=slot.name)
                )
                slot.background_done = True

    # -- operator commands ----------------------------------------------------------------------
    def _apply_commands(self) -> None:
        for slot in self.slots.values():
            for name, query, request in slot.control.pending():
                if name == "cancel":
                    self.request_cancel()
                    slot.control.answer(
                        query, {"ok": True, "state": "cancelling", "mission": "watch"}
                    )
                elif name == "status":
                    slot.control.answer(query, self.status_record(slot))
                elif slot.active is None and (background := slot.running_background):
                    background.executive.handle_command(name, query, request)
                elif name != "heartbeat":
                    slot.control.refuse(
                        query,
                        f"eva watch: '{name}' is not possible for {slot.name} now ({slot.state})",
                    )

    def status_record(self, slot: RobotSlot) -> dict[str, Any]:
        background = slot.background.executive.status_record() if slot.background else None
        return {
            "mission": "watch",
            "robot": slot.name,
            "state": self._doing(slot),
            "t": self.time,
            "alarms": len(self.record.alarms),
            "queued": len(self.alarm_queue),
            "background": background,
            "fleet": {s.name: s.state for s in self.slots.values()},
        }

    def _doing(self, slot: RobotSlot) -> str:
        if slot.active is not None and slot.active.alarm is not None:
            skill = slot.active.executive.ctx.active_skill or "-"
            return f"alarm {slot.active.alarm.detector}: {skill}"
        if slot.state == "patrolling" and slot.background is not None:
            return f"background: {slot.background.executive.ctx.active_skill or '-'}"
        if slot.state == "paused":
            return "background: paused"
        return slot.state

    # -- detectors and alarms ----------------------------------------------------------------
    def _read_detectors(self) -> None:
        raised, silent = self.detectors.read(self.time)
        for alarm in raised:
            self._raise(alarm)
        for detector in silent:
            self._event("detector_silent", None, detector=detector)

    def _raise(self, alarm: Alarm) -> None:
        accepted = self.alarm_queue.push(alarm)
        kind = "alarm_raised" if accepted else "alarm_deduplicated"
        self._event(kind, None, detector=alarm.detector, level=alarm.level)
        if not accepted:
            return
        mission = self.triggered[alarm.trigger].path
        record = alarm.open_record(mission, robot=None, chosen=None, reassignments=[])
        self.record.alarms.append(record)
        self._publish(record, "queued")

    def _publish(self, record: dict[str, Any], state: str) -> None:
        message = protocol.encode({**record, "state": state})
        for name, publisher in self._publishers.items():
            if not self.slots[name].lost:
                publisher.put(message)

    def _dispatch(self) -> None:
        """Give due alarms to robots, highest level first, while robots can take them."""
        oldest = self.alarm_queue.oldest()
        if oldest is None or self.time - oldest < GATHER_S:
            return
        waiting: list[Alarm] = []
        while (alarm := self.alarm_queue.pop()) is not None:
            if not any(
                may_answer(alarm.level, slot.state, self._handling(slot)) for slot in self.alive()
            ):
                waiting.append(alarm)  # every robot is busy with an alarm as high: no planning
                continue
            choice = choose(alarm.level, self._candidates(alarm))
            if choice is None:
                waiting.append(alarm)
                continue
            self._assign(alarm, choice)
        for alarm in waiting:
            self.alarm_queue.requeue(alarm)

    def _candidates(self, alarm: Alarm) -> list[Candidate]:
        found = []
        for slot in self.alive():
            pose = slot.backend.pose
            length, planned = plan_length(slot.backend, alarm.position)
            handling = self._handling(slot)
            found.append(
                Candidate(
                    slot.name,
                    slot.state,
                    straight_distance(pose, alarm.position),
                    length,
                    planned,
                    handling,
                )
            )
        return found

    @staticmethod
    def _handling(slot: RobotSlot) -> float | None:
        """The level of the alarm ``slot``'s robot is answering, or None."""
        return slot.active.alarm.level if slot.active and slot.active.alarm else None

    def _assign(self, alarm: Alarm, choice: Choice) -> None:
        slot = self.slots[choice.robot]
        if choice.preempts and slot.active is not None:
            self._withdraw(
                slot,
                f"preempted by the alarm of {alarm.detector} (level {alarm.level:g})",
                "preempted",
            )
        mission = self.triggered[alarm.trigger]
        params = {**self._own_params(slot, mission), "alarm": alarm.params()}
        try:
            compiled = compile_mission(mission.path, params)
        except MissionError as exc:
            alarm.record["outcome"] = "failed"
            self._event(
                "alarm_failed", slot.name, detector=alarm.detector, message=str(exc).splitlines()[0]
            )
            self.alarm_queue.done(alarm)
            return
        if (background := slot.running_background) is not None:
            # Suspended in place (its goals cancelled); the response's first goal takes
            # over the motion, so the fleet loop does not wait for the robot to stop.
            suspend_tree(background.executive.tree.root)
            background.executive.ctx.record(
                "preempted", None, by=compiled.mission.name, detector=alarm.detector
            )
        alarm.record["robot"] = slot.name
        if alarm.record["chosen"] is None:
            alarm.record["chosen"] = {"t": round(self.time, 3), **choice.record()}
        else:
            alarm.record["reassignments"][-1].update(to=slot.name, why=choice.why)
        self._event("alarm_handling", slot.name, detector=alarm.detector, why=choice.why)
        self._publish(alarm.record, "handling")
        n = len(self.record.runs) + sum(1 for s in self.slots.values() if s.active) + 1
        directory = self.report_dir / f"alarm-{n:02d}-{alarm.detector}-{slot.name}"
        slot.active = self._start(slot, compiled, directory, alarm)

    def _own_params(self, slot: RobotSlot, mission: TriggeredMission) -> dict[str, Any]:
        declared = mission.compiled.mission.params
        return {
            k: v
            for k, v in self.params.get(slot.name, {}).items()
            if k in declared and k != "alarm"
        }

    def _finish_alarm(self, slot: RobotSlot) -> None:
        run = slot.active
        assert run is not None and run.alarm is not None
        status, reason = run.executive.outcome() or (FAILURE, None)
        close_alarm_record(run, status, self.report_dir)  # first: the run's report has it
        self.record.runs.append(
            end_run(run, status, reason, slot.backend, self.report_dir, robot=slot.name)
        )
        slot.alarms_answered += 1
        self._event(
            "alarm_closed",
            slot.name,
            detector=run.alarm.detector,
            outcome=run.alarm.record["outcome"],
        )
        self._publish(run.alarm.record, "closed")
        self.alarm_queue.done(run.alarm)
        slot.active = None
        self._resume_background(slot, run.alarm)

    def _resume_background(self, slot: RobotSlot, alarm: Alarm) -> None:
        if (background := slot.running_background) is not None:
            resume_after_alarm(background.executive, alarm.detector)

    def _withdraw(self, slot: RobotSlot, why: str, reason: str) -> None:
        """Take ``slot`` off its alarm (it goes back to the queue, first of its level);
        ``reason``: the run's (``preempted``, ``taken_over``, ``backend_lost``)."""
        run = slot.active
        assert run is not None and run.alarm is not None
        if not slot.lost:  # an operator's robot is theirs to stop: no wait for it
            run.executive.halt(wait=reason != "taken_over")
        self.record.runs.append(
            end_run(
                run,
                CANCELLED if not slot.lost else FAILURE,
                reason,
                slot.backend,
                self.report_dir,
                robot=slot.name,
            )
        )
        run.alarm.record["reassignments"].append(
            {"t": round(self.time, 3), "from": slot.name, "to": None, "reason": why}
        )
        self._event("alarm_reassigned", slot.name, detector=run.alarm.detector, reason=why)
        slot.active = None
        self.alarm_queue.requeue(run.alarm, urgent=True)
        if not slot.lost:
            self._resume_background(slot, run.alarm)

    def _lose(self, slot: RobotSlot, message: str) -> None:
        """A robot's backend is gone: its alarm goes to the next robot at once."""
        slot.lost = True
        self._event("backend_lost", slot.name, message=message)
        if slot.active is not None:
            self._withdraw(slot, f"{slot.name}'s backend was lost ({message})", "backend_lost")
        if (background := slot.running_background) is not None:
            self.record.runs.append(
                end_run(
                    background,
                    FAILURE,
                    "backend_lost",
                    slot.backend,
                    self.report_dir,
                    robot=slot.name,
                )
            )
            slot.background_done = True

    # -- runs -------------------------------------------------------------------------
    def _start(
        self, slot: RobotSlot, compiled: CompiledMission, directory: Path, alarm: Alarm | None
    ) -> ActiveRun:
        stack = ExitStack()
        context = new_context(slot.backend, directory, compiled, stack)
        # An alarm response publishes its tree and status on the robot's control keys too
        # (the monitor and the console follow it), but the fleet keeps its commands.
        executive = Executive(compiled, slot.backend, context, self.args.tick, None, slot.control)
        executive.setup()
        executive.begin()
        return ActiveRun(executive, directory, alarm, stack)

    def _shutdown(self) -> None:
        for slot in self.slots.values():
            for run, is_alarm in ((slot.active, True), (slot.background, False)):
                if run is None or (not is_alarm and slot.background_done):
                    continue
                if not slot.lost:
                    run.executive.halt()
                cut_alarm_record(run, self.report_dir)  # first: the run's report holds it
                self.record.runs.append(
                    end_run(
                        run,
                        CANCELLED,
                        "watch_ended",
                        slot.backend,
                        self.report_dir,
                        robot=slot.name,
                    )
                )
            slot.active = None
            slot.background_done = True

    def _event(self, type_: str, robot: str | None, **detail: Any) -> None:
        entry: dict[str, Any] = {"t": round(self.time, 3), "type": type_, "detail": detail}
        if robot is not None:
            entry["robot"] = robot
        self.record.events.append(entry)

    def watch_record(self, status: str) -> dict[str, Any]:
        return {
            "status": status,
            "sim_time_s": self.time,
            "robots": {
                s.name: {"state": s.state, "alarms_answered": s.alarms_answered}
                for s in self.slots.values()
            },
            "alarms": self.record.alarms,
            "runs": self.record.runs,
            "events": self.record.events,
        }


def split_params(params: dict[str, Any], robots: list[str]) -> dict[str, dict[str, Any]]:
    """``--param NAME=V`` for every robot, ``--param ROBOT:NAME=V`` for one (it wins)."""
    shared = {k: v for k, v in params.items() if ":" not in k}
    own: dict[str, dict[str, Any]] = {robot: dict(shared) for robot in robots}
    for key, value in params.items():
        if ":" in key:
            robot, _, name = key.partition(":")
            if robot not in own:
                raise ValueError(
                    f"--param {key}: '{robot}' is not one of --robots {','.join(robots)}"
                )
            own[robot][name] = value
    return own


def parse_robots(text: str) -> list[str]:
    """``a,b,c`` -> names, each a valid robot name, no repeats (ValueError otherwise)."""
    names = [part.strip() for part in text.split(",")]
    for name in names:
        try:
            protocol.check_robot_name(name)
        except ValueError as exc:  # ("alpha," has an empty name: say where it came from)
            raise ValueError(f"--robots {text}: {exc}") from None
    if len(set(names)) != len(names):
        raise ValueError(f"--robots {text}: a robot is named twice")
    return names


def fleet_finish_line(watcher: FleetWatcher, status: str) -> str:
    lost = [s.name for s in watcher.slots.values() if s.lost]
    return (
        f"watch: {status}, {len(watcher.slots)} robots"
        + (f" ({', '.join(lost)} lost)" if lost else "")
        + f", {alarm_tally(watcher.record.alarms)}"
    )


def fleet_command(args: argparse.Namespace, params: dict[str, Any]) -> int:
    """``eva watch FILE... --robots a,b,c``: exit 0, 1 (backends lost), 2 (bad input),
    130 (cancelled)."""
    from eva_missions.runner import InputError, check_backend_arguments, prepare_report_dir

    try:
        robots = parse_robots(args.robots)
        if getattr(args, "schedule", None):
            raise InputError(
                "eva watch: --robots does not go with --schedule (one robot runs a schedule)"
            )
        per_robot = split_params(params, robots)
        background, triggered = _load_fleet(args.files, per_robot, params)
        endpoints = _endpoints(args)
        if len(endpoints) not in (0, 1, len(robots)):
            raise InputError(
                f"eva watch: --connect: {len(endpoints)} endpoints for {len(robots)} robots: "
                "give one (a fleet simulator or a router) or one for each robot"
            )
        check_backend_arguments(args, "watch")
        report_dir = Path(args.report)
        prepare_report_dir(report_dir, "watch")
    except (MissionError, InputError, ValueError) as exc:
        print(
            str(exc)
            if not isinstance(exc, ValueError) or isinstance(exc, InputError)
            else f"eva watch: {exc}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    try:
        with ExitStack() as stack:
            session, backends = connect_fleet(args, robots, endpoints, report_dir, stack)
            watcher = FleetWatcher(
                args, per_robot, background, triggered, session, backends, report_dir
            )
            stack.callback(watcher.close)
            previous = cancel_on_signals(watcher.request_cancel)
            try:
                status = watcher.run(args.duration)
            finally:
                restore_signals(previous)
            (report_dir / "watch.json").write_text(
                json.dumps(watcher.watch_record(status), indent=1, default=str)
            )
    except InputError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    finish_line(
        sys.stderr, fleet_finish_line(watcher, status) + f", report in {report_dir}/watch.json"
    )
    if status == CANCELLED:
        return EXIT_INTERRUPTED
    return EXIT_OK if status != FAILURE else EXIT_FAILURE


def _load_fleet(
    files: list[str], per_robot: dict[str, dict[str, Any]], given: dict[str, Any]
) -> tuple[dict[str, CompiledMission | None], list[TriggeredMission]]:
    """Each robot's background mission compiled with its own parameters; the triggered
    missions (compiled with defaults, to check them up front). ``given``: --param as
    given (``ROBOT:NAME`` keys included), for the messages."""
    prefixed: dict[str, list[str]] = {}
    for key in given:
        if ":" in key:
            robot, _, name = key.partition(":")
            prefixed.setdefault(robot, []).append(name)
    from eva_missions.runner import InputError
    from eva_missions.watch import load_missions

    background: dict[str, CompiledMission | None] = {}
    triggered: list[TriggeredMission] = []
    for robot, params in per_robot.items():
        try:
            given_as = {name: f"{robot}:{name}" for name in prefixed.get(robot, ())}
            background[robot], triggered = load_missions(files, params, given_as=given_as)
        except MissionError as exc:  # which robot's parameters (ROBOT:NAME=VALUE or all)
            raise InputError(f"eva watch: robot {robot}: {str(exc).splitlines()[0]}") from None
    return background, triggered


def _endpoints(args: argparse.Namespace) -> list[str]:
    """``--connect EP[,EP...]``: a fleet simulator, a router, or each robot's backend.
    The first is left in ``args.connect`` for the shared checks."""
    if args.connect is None:
        return []
    endpoints = [part.strip() for part in str(args.connect).split(",")]
    from eva_missions.runner import InputError
    from eva_missions.transport.session import validate_endpoint

    for endpoint in endpoints:
        try:
            validate_endpoint(endpoint)
        except ValueError as exc:
            raise InputError(f"eva watch: --connect: {exc}") from None
    args.connect = endpoints[0]
    return endpoints


def connect_fleet(
    args: argparse.Namespace,
    robots: list[str],
    endpoints: list[str],
    report_dir: Path,
    stack: ExitStack,
) -> tuple[Any, dict[str, Backend]]:
    """One session for the fleet: the embedded fleet simulator unless ``endpoints`` (a
    fleet simulator, a router the robots' backends reach, or each backend); a Backend
    per robot, each connected (InputError naming the robot that does not answer)."""
    from eva_missions.embedded_sim import spawn_embedded_sim
    from eva_missions.runner import (
        InputError,
        await_backend,
        check_robot_free,
        open_executive_session,
    )

    sim = None
    if not endpoints:
        if args.world is None:
            raise InputError(
                "eva watch: --robots needs --world (a world with those robots: "
                "'robots:' in it) or --connect"
            )
        report_dir.mkdir(parents=True, exist_ok=True)
        speed = FLEET_SPEED if args.speed is None else args.speed
        sim = spawn_embedded_sim(
            args.world, robots, speed, args.seed, report_dir / "sim_truth.json"
        )
        stack.callback(sim.stop)
        endpoints = [sim.endpoint]
    session = open_executive_session(endpoints, args.control, "watch", spawned=sim is not None)
    stack.enter_context(session)
    backends: dict[str, Backend] = {}
    for robot in robots:
        backend = Backend(session, robot, reconnect_s=getattr(args, "reconnect_s", 0.0))
        stack.callback(backend.close)
        try:
            await_backend(backend, sim, f"eva watch: robot {robot}")
        except InputError:
            refusal = sim.failure() if sim is not None else None
            if refusal is not None:  # the fleet simulator's own (a robot its world lacks)
                raise InputError(f"eva watch: {refusal.removeprefix('eva sim: ')}") from None
            raise
        if sim is None:
            check_robot_free(backend, "eva watch")
        backends[robot] = backend
    return session, backends
