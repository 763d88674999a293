"""``eva run``: compile, connect (or start the embedded simulator), execute, report."""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import sys
import threading
from contextlib import ExitStack
from pathlib import Path
from typing import TYPE_CHECKING, Any

from eva_missions import protocol
from eva_missions.backend import Backend
from eva_missions.context import Event, MissionContext, ReportSections
from eva_missions.control import ControlServer
from eva_missions.embedded_sim import EmbeddedSimulator
from eva_missions.executive import CANCELLED, SUCCESS, Executive, RunResult
from eva_missions.exit_status import EXIT_BAD_INPUT, EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK
from eva_missions.journal import (
    JournalError,
    load_journal,
    mission_of,
    route_progress,
    unfinished_mission,
)
from eva_missions.language.compiler import CompiledMission, compile_mission
from eva_missions.language.errors import MissionError
from eva_missions.nodes.base import ensure_operator
from eva_missions.operator import OperatorChannel
from eva_missions.progress import ProgressLine, finish_line, log_lines_wanted, log_printer
from eva_missions.report.json_report import Report, build_report, write_report
from eva_missions.signals import cancel_on_signals, restore_signals
from eva_missions.transport.errors import TransportError
from eva_missions.transport.session import check_exposed_listeners, open_session, validate_endpoint

if TYPE_CHECKING:
    import zenoh

EMBEDDED_CONNECT_TIMEOUT_S = 30.0  # a fresh child process on a slow machine
CONNECT_TIMEOUT_S = 10.0


# A shorter tick is no executive's: the simulator steps in 0.05 s, and a backend asked for
# a step far below its clock's resolution advances no time at all (a run that never ends).
MIN_TICK_S = 0.01


def open_executive_session(
    backend_endpoint: str | list[str],
    control_endpoint: str | None,
    command: str,
    spawned: bool = False,
) -> zenoh.Session:
    """Connect to the backend; listen on the control endpoint so that ``eva pause`` and
    friends in another terminal reach this executive. A busy control port (another run has
    it) is bad input: the operator's commands would reach that other run, so nothing
    starts (InputError, exit 2) unless ``--control none`` says to run without remote
    control. ``backend_endpoint``: one, or a list (a fleet's backends)."""
    backends = [backend_endpoint] if isinstance(backend_endpoint, str) else backend_endpoint
    if control_endpoint:
        try:
            return open_session(
                listen=[control_endpoint], connect=backends, mode="router", fast_retry=spawned
            )
        except Exception as exc:  # noqa: BLE001 - zenoh raises ZError when the port is taken
            raise InputError(
                f"eva {command}: --control {control_endpoint}: cannot listen there "
                f"({zenoh_reason(exc)}); another run may hold it: give another --control "
                "endpoint, or --control none to run without remote control"
            ) from None
    try:
        return open_session(connect=backends, fast_retry=spawned)
    except Exception as exc:  # noqa: BLE001 - zenoh's ZError: one line, not a traceback
        raise InputError(f"eva {command}: cannot open a zenoh session ({exc})") from None


def zenoh_reason(exc: BaseException) -> str:
    """Zenoh's error text without the library's source locations (`` at /path/x.rs:61``)."""
    text = re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(exc))
    text = re.sub(r"^Can not create a new TCP listener bound to \S+: ", "", text)
    return (
        " ".join(text.replace("[", "").replace("]", "").split()).rstrip(".") or type(exc).__name__
    )


class InputError(Exception):
    """Bad command-line input found before anything starts; the message is one line."""


def check_backend_arguments(args: argparse.Namespace, command: str) -> str | None:
    """Validate the arguments shared by ``eva run`` and ``eva watch``; return --connect."""
    if args.world is not None and args.connect is not None:
        raise InputError(
            f"eva {command}: --world applies to the embedded simulator only; drop it with --connect"
        )
    try:
        protocol.check_robot_name(args.robot)
    except protocol.ProtocolError as exc:
        raise InputError(f"eva {command}: {exc}") from None
    if not MIN_TICK_S <= args.tick <= 1.0:  # written so that nan fails too
        raise InputError(
            f"eva {command}: --tick must be from {MIN_TICK_S:g} to 1 sim seconds, got {args.tick:g}"
        )
    if args.world is not None:
        from sim_backend.world import WorldError, load_world

        try:
            load_world(args.world)
        except WorldError as exc:
            raise InputError(f"eva {command}: {exc}") from None
    if isinstance(args.control, str) and args.control.strip().lower() == "none":
        args.control = None  # no remote control: nothing listens
    for option in ("connect", "control"):
        value = getattr(args, option)
        try:
            if value is not None:  # an empty one is refused, not taken for the default
                validate_endpoint(value)
        except ValueError as exc:
            raise InputError(f"eva {command}: --{option}: {exc}") from None
    if args.control:
        try:  # the control endpoint takes pause, cancel and goto: as guarded as a backend's
            check_exposed_listeners([args.control], "--control")
        except ValueError as exc:
            raise InputError(f"eva {command}: {exc}") from None
    connect: str | None = args.connect
    return connect


def prepare_report_dir(report_dir: Path, command: str) -> None:
    """Create the report folder and prove it takes a file, before anything moves: a
    folder that cannot be created or written is bad input (exit 2), not a lost run."""
    probe = report_dir / f".eva-write-test-{os.getpid()}"
    try:
        report_dir.mkdir(parents=True, exist_ok=True)
        with probe.open("wb") as handle:
            handle.write(b"eva")
            handle.flush()
            os.fsync(handle.fileno())
        probe.unlink()
    except OSError as exc:
        raise InputError(
            f"eva {command}: --report {report_dir}: cannot write there ({exc.strerror or exc})"
        ) from None
    _lock_report_dir(report_dir, command)


# Report folders this process holds (the locks last as long as the process: its exit,
# a SIGKILL included, releases them).
_HELD_REPORT_LOCKS: dict[Path, int] = {}


def _lock_report_dir(report_dir: Path, command: str) -> None:
    """Hold ``report_dir`` for this process: two runs or watches writing one journal and
    one state file interleave and tear their lines. InputError if another holds it."""
    import fcntl

    path = (report_dir / ".eva.lock").resolve()
    if path in _HELD_REPORT_LOCKS:
        return  # held already (a second use in this process)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.read(fd, 32).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise InputError(
            f"eva {command}: --report {report_dir}: in use by another eva run or eva watch "
            f"(pid {holder}); give another --report"
        ) from None
    except OSError:  # a file system without locks (some network mounts): go on unlocked
        os.close(fd)
        return
    os.ftruncate(fd, 0)
    os.write(fd, str(os.getpid()).encode())
    _HELD_REPORT_LOCKS[path] = fd


def start_embedded_sim(
    args: argparse.Namespace, report_dir: Path, stack: ExitStack
) -> EmbeddedSimulator:
    """The embedded simulator's child process, started (not yet waited for); ``stack``
    stops it. Its ``sim_truth.json`` goes to ``report_dir`` when it stops."""
    sim = EmbeddedSimulator.for_command(args, report_dir)
    stack.callback(sim.stop)
    return sim


def connect_backend(
    args: argparse.Namespace,
    report_dir: Path,
    stack: ExitStack,
    command: str,
    sim: EmbeddedSimulator | None = None,
) -> tuple[Any, Backend]:
    """Start the embedded simulator unless --connect (or use ``sim``, started already);
    open the session; wait for the backend.

    Everything opened is closed by ``stack``. Raises InputError when no backend comes up.
    """
    endpoint = args.connect
    if endpoint is None:
        if sim is None:
            sim = start_embedded_sim(args, report_dir, stack)
        endpoint = sim.endpoint
    session = open_executive_session(endpoint, args.control, command, spawned=sim is not None)
    stack.enter_context(session)
    backend = Backend(session, args.robot, reconnect_s=getattr(args, "reconnect_s", 0.0))
    stack.callback(backend.close)
    await_backend(backend, sim, f"eva {command}")
    if sim is None:  # a robot of its own: a private simulator drives nothing else
        check_robot_free(backend, f"eva {command}")
    return session, backend


def check_robot_free(backend: Backend, prefix: str) -> None:
    """InputError when another executive drives the robot now: this one has sent no goal
    yet, so a goal under way is another's (an ``eva run`` or ``eva watch`` on the same
    backend, or ISAR), which this run's first goal would preempt without a word."""
    under_way = protocol.goals_under_way(backend.snapshot)
    if under_way:
        raise InputError(
            f"{prefix}: robot '{backend.keys.robot}' is busy: another executive's goal "
            f"{under_way[0]} is under way (another eva run or eva watch, or ISAR, drives "
            "it); stop that one first"
        )


def await_backend(backend: Backend, sim: EmbeddedSimulator | None, prefix: str) -> None:
    """Connect ``backend``; InputError ``PREFIX: why`` when it does not come. With the
    embedded simulator ``sim``: a longer wait (a fresh child process), ended at once if
    the child dies starting, and the child's own error line as the why."""
    try:
        if sim is None:
            backend.connect(CONNECT_TIMEOUT_S)
        else:
            backend.connect(EMBEDDED_CONNECT_TIMEOUT_S, gone=sim.exited)
    except TransportError as exc:
        failure = sim.failure() if sim is not None else None
        raise InputError(f"{prefix}: {failure or exc}") from None


def run_command(
    args: argparse.Namespace, params: dict[str, Any], sim: EmbeddedSimulator | None = None
) -> int:
    """``eva run``. ``sim``: the embedded simulator, started already by the caller
    (``embedded_sim.early_simulator``); without it and without --connect one starts here."""
    try:
        resume = _resume_state(args, params)
        if args.mission is None:
            raise InputError("eva run: a mission file is needed (or --resume DIR)")
        report_dir = Path(args.resume or args.report)
        check_backend_arguments(args, "run")
        if resume is None:
            _keep_unfinished_journal(report_dir)
        with ExitStack() as stack:
            if sim is None and args.connect is None:
                sim = start_embedded_sim(args, report_dir, stack)
            elif sim is not None:
                stack.callback(sim.stop)
            try:
                compiled = compile_mission(args.mission, params)
                if compiled.library:
                    raise InputError(
                        f"eva run: {args.mission}: a library of subtrees (no 'root'): "
                        "include it from a mission"
                    )
                prepare_report_dir(report_dir, "run")
            except BaseException:
                if sim is not None:
                    sim.discard()  # nothing ran: no truth file, no report folder
                raise
            session, backend = connect_backend(args, report_dir, stack, "run", sim)
            return _execute(compiled, args, session, backend, report_dir, stack, resume, sim)
    except MissionError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except (InputError, JournalError) as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT


def _keep_unfinished_journal(report_dir: Path) -> None:
    """A report folder holding the journal of a run that never ended is that run's only
    way back (``--resume``): a new run there would overwrite it."""
    name = unfinished_mission(report_dir / "events.jsonl")
    if name is not None:
        raise InputError(
            f"eva run: --report {report_dir} holds the journal of '{name}', a run that never "
            f"ended: go on with it (eva run --resume {report_dir}), or give another --report"
        )


def _resume_state(args: argparse.Namespace, params: dict[str, Any]) -> list[Event] | None:
    """With --resume: the journal's events; its mission file and parameters fill in
    what the command line does not give (``params`` is updated in place)."""
    if args.resume is None:
        return None
    events = load_journal(Path(args.resume) / "events.jsonl")
    ended = [e for e in events if e["type"] == "mission_end"]
    if ended:  # resuming it would run the mission again from a clock at 0
        detail = ended[-1].get("detail") or {}
        raise JournalError(
            f"eva run: --resume {args.resume}: the mission in this journal already ended "
            f"({detail.get('status', '?')} at t={ended[-1].get('t', '?')} s sim); "
            "nothing to resume: start a new run with --report"
        )
    journal_mission, journal_params = mission_of(events)
    start = next(e for e in events if e["type"] == "mission_start")
    journal_file = start.get("detail", {}).get("file")
    if args.mission is None:
        args.mission = journal_file
    elif _mission_name(args.mission) not in (journal_mission, None):
        raise JournalError(
            f"eva run: --resume {args.resume}: its journal is of mission '{journal_mission}' "
            f"({journal_file}), not of {args.mission}: leave the mission file out to resume it"
        )
    for key, value in journal_params.items():
        params.setdefault(key, value)
    return events


def _mission_name(path: str) -> str | None:
    """The ``mission:`` name written in the file at ``path``; None when the file cannot
    say (compiling it reports why)."""
    from eva_missions.language.yaml_loader import MapNode, ScalarNode, load_yaml

    try:
        root = load_yaml(path)
    except MissionError:
        return None
    name = root.get("mission") if isinstance(root, MapNode) else None
    return str(name.value) if isinstance(name, ScalarNode) else None


def new_context(
    backend: Backend,
    report_dir: Path,
    compiled: CompiledMission,
    stack: ExitStack,
    resume: list[Event] | None = None,
) -> MissionContext:
    """A mission's context with its journal; a resumed one starts from the journal's
    events and route progress, and appends to the journal."""
    context = MissionContext(backend, report_dir, compiled.mission.params)
    context.operator = OperatorChannel()
    if resume is not None:
        context.events = list(resume)
        for node, progress in route_progress(resume).items():
            context.blackboard[f"{node}.progress"] = progress
    context.open_journal(report_dir / "events.jsonl", append=resume is not None)
    if resume is not None:
        context.record("resumed_from_journal", compiled.mission.name, events=len(resume))
    stack.callback(context.close_journal)
    return context


def write_run_report(
    compiled: CompiledMission,
    result: RunResult,
    context: MissionContext,
    backend: Backend,
    report_dir: Path,
    extra: ReportSections | None = None,
) -> Report:
    """report.json and report.html of a run; ``extra`` adds top-level fields to both."""
    report = build_report(compiled.mission.name, result, context, backend.info, backend.pose, extra)
    write_report(report_dir, report)
    _write_html(report_dir, report)
    return report


def _execute(
    compiled: CompiledMission,
    args: argparse.Namespace,
    session: Any,
    backend: Backend,
    report_dir: Path,
    stack: ExitStack,
    resume: list[Event] | None = None,
    sim: EmbeddedSimulator | None = None,
) -> int:
    context = new_context(backend, report_dir, compiled, stack, resume)
    control = ControlServer(session, args.robot)
    stack.callback(control.close)
    ensure_operator(context).listeners.append(lambda q: control.publish_question(q.to_record()))
    executive = Executive(
        compiled, backend, context, args.tick, ProgressLine.for_stream(sys.stderr), control
    )
    executive.setup()
    if log_lines_wanted():
        context.log_sink = log_printer(sys.stdout, sys.stderr, lambda: executive.started_t)

    def on_link(event: str, detail: dict[str, Any]) -> None:
        context.record(event, None, **detail)

    backend.on_link = on_link
    previous = cancel_on_signals(executive.request_cancel)
    threading.Thread(target=_warm_up_report, name="report-warm-up", daemon=True).start()
    try:
        result = executive.run(args.max_time)
    finally:
        restore_signals(previous)
    backend.on_link = None  # the mission is over: the link's fate is no longer journaled
    if sim is not None:
        sim.begin_stop()  # the simulator stops while the report is written
    summary = result.summary()
    outcome = (
        f"{compiled.mission.name}: {result.status}"
        + (f" ({summary})" if summary else "")
        + f" after {result.sim_time_s:.1f} s sim"
    )
    try:
        write_run_report(compiled, result, context, backend, report_dir)
    except (OSError, ValueError, TypeError, RecursionError) as exc:
        print(f"eva run: report.json not written ({type(exc).__name__}: {exc})", file=sys.stderr)
        finish_line(sys.stdout, f"{outcome}, no report", clear=sys.stderr)
        return EXIT_FAILURE
    finish_line(sys.stdout, f"{outcome}, report in {report_dir}/report.json", clear=sys.stderr)
    if result.status == SUCCESS:
        return EXIT_OK
    return EXIT_INTERRUPTED if result.status == CANCELLED else EXIT_FAILURE


def _warm_up_report() -> None:
    """Load what report.html needs (Jinja2, the templates, the canvas) while the mission
    runs, when this process mostly waits on the backend: after the mission the report is
    all that stands between the operator and the result. Errors surface when it is
    written."""
    with contextlib.suppress(Exception):
        from eva_missions.report.html import environment

        env = environment()
        for name in env.list_templates():
            env.get_template(name)


def _write_html(report_dir: Path, report: Report) -> None:
    """report.html, map.png, heatmap.png beside report.json; a failure here loses no data."""
    from eva_missions.report.html import write_html_report

    try:
        write_html_report(report_dir, report)
    except Exception as exc:  # noqa: BLE001 - report.json is written; the pictures are extra
        print(f"eva run: warning: report.html not written ({exc})", file=sys.stderr)
