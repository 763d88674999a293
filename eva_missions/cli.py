"""The ``eva`` command.

Exit status: 0 success, 1 mission failure, 2 bad input, 130 interrupted. Every error is
one line naming the file, line or argument at fault; never a traceback.
"""

from __future__ import annotations

import argparse
import errno
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, NoReturn

from eva_missions import arg_types
from eva_missions.exit_status import (
    EXIT_BAD_INPUT,
    EXIT_FAILURE,
    EXIT_INTERRUPTED,
    EXIT_OK,
    leaving_process,
)
from eva_missions.protocol import DEFAULT_ROBOT
from eva_missions.registry import PluginError

if TYPE_CHECKING:
    from datetime import datetime


class UsageError(Exception):
    """Bad command-line input; the message is the one line to print."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        raise UsageError(f"{self.prog}: {message}")


def parse_param(text: str) -> tuple[str, Any]:
    """``NAME=VALUE`` with VALUE parsed as YAML (``goal=[1.0,-2.3,0]``); ``ROBOT:NAME``
    gives one robot of a fleet its own value (``eva watch --robots``).

    The value goes through the mission files' bounded loader (size, nesting, nodes after
    alias expansion, no tags): a value is as untrusted as a mission file.
    """
    from eva_missions.language.errors import MissionError, printable
    from eva_missions.language.yaml_loader import load_yaml_text

    name, sep, raw = text.partition("=")
    robot, colon, bare = name.rpartition(":")  # ROBOT:NAME: one robot of a fleet's
    if not sep or not bare.isidentifier() or not name.isascii() or (colon and not robot):
        raise UsageError(printable(f"--param '{_cut(text)}': expected NAME=VALUE"))
    if not raw.strip():
        return name, ""
    try:
        value = load_yaml_text(raw, f"--param {name}").to_python()
    except MissionError as exc:
        raise UsageError(str(exc.diagnostics[0])) from None
    return name, value


def _cut(text: str, limit: int = 80) -> str:
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _add_mission_arguments(parser: argparse.ArgumentParser) -> None:
    """What `eva run` and `eva watch` share: the backend, the run and the control plane."""
    from eva_missions.remote import DEFAULT_CONTROL_ENDPOINT
    from sim_backend.main import parse_speed

    parser.add_argument("--world", default=None, help="world file for the embedded simulator")
    parser.add_argument(
        "--report",
        type=arg_types.folder,
        default="report",
        help="report directory (default: ./report)",
    )
    parser.add_argument("--connect", default=None, help="zenoh endpoint of a running backend")
    parser.add_argument("--robot", default=None, help="robot name (default eva)")
    parser.add_argument(
        "--speed", type=parse_speed, default=None, help="real-time factor or 'max' (default)"
    )
    parser.add_argument(
        "--seed", type=arg_types.seed, default=0, help="random seed of the embedded simulator"
    )
    parser.add_argument(
        "--param", action="append", default=[], help="NAME=VALUE (YAML), repeatable"
    )
    parser.add_argument(
        "--tick",
        type=float,
        default=0.1,
        help="tick period in sim seconds (default 0.1, from 0.01 to 1; the simulator steps 0.05 s)",
    )
    parser.add_argument(
        "--reconnect-s",
        type=arg_types.bounded_seconds,
        default=0.0,
        help="when the link to the backend stalls or drops, wait this long (wall seconds) for "
        "it to come back and go on from where the mission was (default 0: fail at once)",
    )
    parser.add_argument(
        "--control",
        default=DEFAULT_CONTROL_ENDPOINT,
        help="endpoint on which operator tools (eva pause, monitor, teleop, ...) reach this run; "
        "in use by another run: exit 2; 'none': no remote control",
    )


def build_parser() -> argparse.ArgumentParser:
    from eva_missions.remote import DEFAULT_CONTROL_ENDPOINT, add_remote_arguments
    from sim_backend.main import add_sim_arguments

    parser = _Parser(
        prog="eva", description="Eva Missions: mission executive for inspection robots."
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    run = sub.add_parser("run", help="run a mission (on the embedded simulator unless --connect)")
    run.add_argument("mission", nargs="?", help="mission YAML file (optional with --resume)")
    run.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="restart the mission of DIR's journal where it was (report goes to DIR)",
    )
    _add_mission_arguments(run)
    run.add_argument(
        "--max-time",
        type=arg_types.positive_seconds,
        default=None,
        help="fail after this many sim seconds",
    )

    watch = sub.add_parser(
        "watch", help="run a patrol and answer the mounted gas detectors' alarms"
    )
    watch.add_argument(
        "files",
        nargs="*",
        help="mission files: one without triggers (background), others with",
    )
    _add_mission_arguments(watch)
    watch.add_argument(
        "--duration",
        type=arg_types.positive_seconds,
        default=None,
        help="stop after this many sim seconds",
    )
    watch.add_argument(
        "--robots",
        default=None,
        metavar="A,B,...",
        help="a fleet: the background mission on every robot, each alarm answered by the "
        "robot that can be there soonest (--param ROBOT:NAME=VALUE for one robot)",
    )
    _add_unattended_arguments(watch)

    sim = sub.add_parser("sim", help="run the simulator backend alone")
    add_sim_arguments(sim)

    from eva_ros1.bridge import add_bridge_arguments
    from eva_ros1.sim_node import add_ros1_sim_arguments

    add_bridge_arguments(sub.add_parser("ros1-bridge", help="serve a ROS 1 robot (rospy node)"))
    add_ros1_sim_arguments(
        sub.add_parser("ros1-sim", help="the simulator published as a ROS 1 TurtleBot3")
    )

    validate = sub.add_parser("validate", help="check mission files without running them")
    validate.add_argument("files", nargs="+", help="mission files")
    validate.add_argument(
        "--param", action="append", default=[], help="NAME=VALUE (YAML), repeatable"
    )
    validate.add_argument(
        "--world", default=None, help="world file: check goals and route points against its map"
    )

    show = sub.add_parser("show", help="print the compiled tree")
    show.add_argument("file")
    show.add_argument("--dot", action="store_true", help="Graphviz DOT text instead")
    show.add_argument("--param", action="append", default=[], help="NAME=VALUE (YAML), repeatable")

    sub.add_parser("schema", help="print the JSON Schema of the mission language (for editors)")

    skills = sub.add_parser("skills", help="list the skills and their arguments")
    skills.add_argument("--markdown", action="store_true", help="as docs/skills.md")

    monitor = sub.add_parser("monitor", help="live terminal view of a running mission")
    monitor.add_argument("--robot", default="eva", help="robot name")
    monitor.add_argument(
        "--connect", default=DEFAULT_CONTROL_ENDPOINT, help="the executive's control endpoint"
    )
    monitor.add_argument(
        "--duration", type=arg_types.positive_seconds, default=None, help="quit after this many s"
    )
    monitor.add_argument("--once", action="store_true", help="print one frame and quit")

    teleop = sub.add_parser(
        "teleop",
        help="drive the robot from the keyboard (t: take over)",
        description=(
            "Keys, one at a time: t takes over or releases, up/down change the speed by "
            "0.125 m/s (up to 0.25), left/right the turn rate by 0.5 rad/s (up to 1), space "
            "stops, q quits (releasing first). From a pipe (a script), the same one per "
            "line: w/s/a/d, a space, t, q; the end of input quits, and nothing answering "
            "for 10 s gives up. While taken over the command goes out at --rate; the "
            "backend stops the robot 0.5 s after the last one (its dead-man)."
        ),
    )
    teleop.add_argument("--robot", default="eva", help="robot name")
    teleop.add_argument(
        "--connect",
        default=DEFAULT_CONTROL_ENDPOINT,
        help="a running executive's control endpoint, or a backend's endpoint",
    )
    teleop.add_argument("--rate", type=float, default=10.0, help="command rate in Hz")
    teleop.add_argument(
        "--duration",
        type=arg_types.positive_seconds,
        default=None,
        help="quit (releasing) after this many wall seconds",
    )

    console = sub.add_parser("console", help="the operator's console in a browser")
    console.add_argument("--robot", default="eva", help="robot shown first")
    console.add_argument(
        "--connect",
        action="append",
        default=None,
        help="a running executive's control endpoint, or a backend's endpoint; repeat it "
        f"for several robots (default {DEFAULT_CONTROL_ENDPOINT})",
    )
    console.add_argument(
        "--http", default="127.0.0.1:8765", help="HOST:PORT to serve on (default loopback)"
    )
    console.add_argument(
        "--token", default=None, help="access token (default: generated when not on loopback)"
    )
    console.add_argument("--cert", default=None, help="TLS certificate (PEM), with --key")
    console.add_argument("--key", default=None, help="TLS private key (PEM), with --cert")

    report = sub.add_parser(
        "report", help="re-render report.html and the pictures from DIR/report.json"
    )
    report.add_argument("dir", help="a report folder (holding report.json)")

    for name, text in (
        ("pause", "pause the running mission in place"),
        ("resume", "resume a paused mission"),
        ("cancel", "cancel the running mission"),
        ("status", "print the running mission's status"),
        ("answer", "answer the operator question a mission asks"),
        ("goto", "send a goal to a running mission (gas survey)"),
        ("capture", "save a camera frame (a mission with the save_frames skill)"),
        ("lockdown", "stop the mission, send the robot home and hold it there (eva watch)"),
        ("release", "end a lockdown (eva watch)"),
        ("alerts", "list eva watch's alerts, or acknowledge them (--ack)"),
    ):
        remote = sub.add_parser(name, help=text)
        if name == "answer":
            remote.add_argument("text", help="the answer, e.g. retry, skip, abort")
            remote.add_argument(
                "--qid", default=None, help="question id (default: the oldest open one)"
            )
        if name == "goto":
            remote.add_argument("x", type=float, nargs="?", default=None, help="map x (m)")
            remote.add_argument("y", type=float, nargs="?", default=None, help="map y (m)")
            remote.add_argument(
                "yaw", type=float, nargs="?", default=None, help="heading (rad, from +x)"
            )
            remote.add_argument(
                "--replace",
                action="store_true",
                help="withdraw the goals sent before (the one being driven stops) first",
            )
            remote.add_argument(
                "--cancel",
                action="store_true",
                help="withdraw every goto goal, the one being driven too (no X Y)",
            )
        if name in ("lockdown", "release"):
            remote.add_argument(
                "--all",
                action="store_true",
                help="every robot on the site (published on eva/site/lockdown)",
            )
        if name == "lockdown":
            remote.add_argument("--reason", default="operator order", help="why (journaled)")
        if name == "alerts":
            remote.add_argument(
                "--ack", default=None, metavar="ID|all", help="acknowledge alert ID, or all"
            )
        add_remote_arguments(remote)

    from eva_missions.router import add_router_arguments
    from eva_missions.transport.config_file import add_zenoh_config_argument

    add_router_arguments(
        sub.add_parser("router", help="a zenoh router between machines (docs/deployment.md)")
    )
    for name, command in sub.choices.items():
        if name in ZENOH_COMMANDS and name != "sim":  # add_sim_arguments has it
            add_zenoh_config_argument(command)
    return parser


# The commands that open zenoh sessions: they take --zenoh-config (default
# $EVA_ZENOH_CONFIG), the settings for TLS, users and access control.
ZENOH_COMMANDS = (
    "run", "watch", "sim", "ros1-bridge", "monitor", "teleop", "console", "router",
    "pause", "resume", "cancel", "status", "answer", "goto", "capture", "lockdown",
    "release", "alerts",
)  # fmt: skip


def _check_spin_setting() -> None:
    """``$EVA_LOCKSTEP_SPIN_S`` (eva_missions.transport.rpc): a bad value is bad input."""
    from eva_missions.transport.rpc import lockstep_spin_s

    try:
        lockstep_spin_s()
    except ValueError as exc:
        raise UsageError(f"eva: {exc}") from None


def _use_zenoh_config(args: argparse.Namespace) -> None:
    """Apply ``--zenoh-config`` (or ``$EVA_ZENOH_CONFIG``) to the sessions of this process."""
    from eva_missions.transport.config_file import ZenohConfigError, resolve_path
    from eva_missions.transport.session import use_zenoh_config

    if args.command not in ZENOH_COMMANDS:
        return
    path = resolve_path(args.zenoh_config)
    if path is None:
        return
    if args.command in ("run", "watch") and not args.connect:
        raise UsageError(
            f"eva {args.command}: --zenoh-config (or $EVA_ZENOH_CONFIG) is for a backend "
            "reached with --connect; the embedded simulator is private to this run"
        )
    try:
        settings = use_zenoh_config(path)
    except ZenohConfigError as exc:
        raise UsageError(f"eva {args.command}: {exc}") from None
    control = getattr(args, "control", None)
    if settings is not None and control and control.strip().lower() != "none":
        if settings.get("transport", "auth", "usrpwd", "user") and not settings.authenticates:
            raise UsageError(
                f"eva {args.command}: --control {control} would refuse every operator tool "
                f"({path} gives a user but no user dictionary): run with --control none and "
                "reach this executive through the routers (docs/deployment.md)"
            )


def _add_unattended_arguments(watch: argparse.ArgumentParser) -> None:
    """``eva watch --schedule``: a day's rounds, unattended (docs/unattended.md)."""
    watch.add_argument(
        "--schedule", default=None, help="schedule YAML: rounds run unattended (see docs)"
    )
    watch.add_argument(
        "--state",
        default=None,
        help="with --schedule: state file kept across restarts (default REPORT/watch-state.json)",
    )
    watch.add_argument(
        "--clock-start",
        type=_clock_start,
        default=None,
        help="with --schedule: the watch clock when the watch first starts, ISO 8601 "
        "(default: now)",
    )
    watch.add_argument(
        "--webhook", default=None, help="with --schedule: URL that receives each alert (POST)"
    )
    watch.add_argument(
        "--idle-tick",
        type=float,
        default=None,
        help="with --schedule: backend seconds a step while the robot waits or charges (default 2)",
    )


def _clock_start(text: str) -> datetime:
    from eva_missions.schedule import parse_time

    try:
        return parse_time(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected an ISO 8601 date and time, got '{_cut(text)}'"
        ) from None


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
        code = _dispatch(args)
        sys.stdout.flush()  # a full disk under stdout is told here, not at the exit
        return code
    except UsageError as exc:
        print(str(exc), file=sys.stderr)
        return EXIT_BAD_INPUT
    except PluginError as exc:  # a broken or clashing plugin installed beside Eva
        print(f"eva: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("eva: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # `eva schema | head`: the reader left; not an error of ours
        _drop_stdout()
        return EXIT_OK
    except OSError as exc:
        if exc.errno not in _OUTPUT_ERRNOS:
            raise
        _drop_stdout()  # what is left in its buffer cannot be written either
        print(f"eva: cannot write the output: {exc.strerror}", file=sys.stderr)
        return EXIT_FAILURE


# The errors of writing the output (``eva schema > /dev/full``): disk full, quota, file
# size limit, device error.
_OUTPUT_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EIO})


def _drop_stdout() -> None:
    import os

    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


def entry_point() -> int:
    """The ``eva`` executable: :func:`main`, for a process that then ends."""
    return leaving_process(main())


def _dispatch(args: argparse.Namespace) -> int:
    _use_zenoh_config(args)
    _check_spin_setting()
    if args.command == "router":
        from eva_missions.router import router_command

        return router_command(args)
    if args.command in ("run", "watch"):
        if getattr(args, "robots", None) is not None and args.robot is not None:
            print(
                "eva watch: --robot does not go with --robots (a fleet names its robots "
                "in --robots)",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        args.robot = args.robot or DEFAULT_ROBOT
    if args.command == "run":
        from eva_missions.embedded_sim import early_simulator

        # The simulator first: it starts on the other core while the executive loads.
        with early_simulator(args) as sim:
            from eva_missions.runner import run_command

            params = dict(parse_param(p) for p in args.param)
            return run_command(args, params, sim)
    if args.command == "watch":
        from eva_missions.watch import watch_command

        return watch_command(args, dict(parse_param(p) for p in args.param))
    if args.command == "sim":
        from sim_backend.main import run

        return run(args)
    if args.command in ("ros1-bridge", "ros1-sim"):
        from eva_ros1 import bridge, sim_node

        if args.command == "ros1-bridge":
            return bridge.run(args)
        return sim_node.run(args)
    if args.command in ("validate", "show", "skills", "schema"):
        from eva_missions.language import commands

        if args.command == "validate":
            params = dict(parse_param(p) for p in args.param)
            return commands.validate_command(args.files, params, args.world)
        if args.command == "show":
            params = dict(parse_param(p) for p in args.param)
            return commands.show_command(args.file, args.dot, params)
        if args.command == "skills" and args.markdown:
            from eva_missions.skill_docs import skills_markdown

            print(skills_markdown(), end="")
            return EXIT_OK
        if args.command == "skills":
            return commands.skills_command()
        return commands.schema_command()
    if args.command == "monitor":
        from eva_missions.monitor import monitor_command

        return monitor_command(args.robot, args.connect, once=args.once, duration=args.duration)
    if args.command == "teleop":
        from eva_missions.teleop_cli import teleop_command

        if not 0 < args.rate <= 100:
            raise UsageError("eva teleop: --rate must be in (0, 100] Hz")
        return teleop_command(args.robot, args.connect, args.rate, duration=args.duration)
    if args.command == "console":
        from eva_missions.console.server import console_command
        from eva_missions.remote import DEFAULT_CONTROL_ENDPOINT

        connect = args.connect or [DEFAULT_CONTROL_ENDPOINT]
        return console_command(connect, args.robot, args.http, args.token, args.cert, args.key)
    if args.command == "report":
        from pathlib import Path

        from eva_missions.report.commands import report_command

        return report_command(Path(args.dir))
    from eva_missions.remote import REMOTE_COMMANDS, remote_command

    if args.command in REMOTE_COMMANDS:
        return remote_command(args)
    raise UsageError(f"eva: unknown command '{args.command}'")


if __name__ == "__main__":
    raise SystemExit(entry_point())
