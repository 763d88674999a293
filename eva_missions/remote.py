"""Small commands for a running mission, over Zenoh: pause, resume, cancel, status, answer,
goto; and for ``eva watch``: lockdown, release, alerts (acknowledge with ``--ack``).

Every request names who sends it (``by``: the local user) for the watcher's audit journal.
``eva lockdown --all`` / ``eva release --all`` publish on ``eva/site/lockdown`` instead, the
platform's own key, which every watcher on the site obeys.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, Any

from eva_missions.arg_types import positive_seconds
from eva_missions.protocol import DEFAULT_ROBOT, Keys
from eva_missions.transport.errors import BackendMissing, RemoteError, TransportError
from eva_missions.transport.rpc import RpcClient
from eva_missions.transport.session import (
    access_hint,
    link_failure,
    open_session,
    validate_endpoint,
)

if TYPE_CHECKING:
    import zenoh

DEFAULT_CONTROL_ENDPOINT = "tcp/127.0.0.1:7448"
REMOTE_COMMANDS = (
    "pause",
    "resume",
    "cancel",
    "status",
    "answer",
    "goto",
    "capture",
    "lockdown",
    "release",
    "alerts",
)
SITE_PUBLISH_WAIT_S = 0.5  # the put reaches the peers before the session closes


def add_remote_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default=None, help="robot name (default eva)")
    parser.add_argument(
        "--connect", default=DEFAULT_CONTROL_ENDPOINT, help="the executive's control endpoint"
    )
    parser.add_argument(
        "--timeout", type=positive_seconds, default=3.0, help="seconds to wait for an answer"
    )


# The orders only an unattended watcher (eva watch --schedule) serves.
WATCHER_COMMANDS = ("lockdown", "release", "alerts")


def remote_command(args: argparse.Namespace) -> int:
    try:
        if getattr(args, "all", False) and args.robot is not None:
            raise ValueError("--all is every robot: it takes no --robot")
        args.robot = args.robot or DEFAULT_ROBOT
        keys = Keys(args.robot)
        validate_endpoint(args.connect)
    except ValueError as exc:
        print(f"eva {args.command}: {exc}", file=sys.stderr)
        return 2
    try:
        key, request = _request(args, keys)
    except ValueError as exc:
        print(f"eva {args.command}: {exc}", file=sys.stderr)
        return 2
    try:
        session = open_session(connect=[args.connect])
    except Exception as exc:  # noqa: BLE001 - zenoh's ZError: a client (--zenoh-config) refused
        print(f"eva {args.command}: {link_failure(exc, [args.connect])}", file=sys.stderr)
        return 1
    with session:
        wait_for_executive(session, keys, min(args.timeout, 2.0))
        if getattr(args, "all", False):
            return _publish_site(session, args.command, request)
        try:
            answer = RpcClient(session, args.timeout).call(key, request)
        except BackendMissing:
            print(f"eva {args.command}: {_nobody_answers(args)}{access_hint()}", file=sys.stderr)
            return 1
        except RemoteError as exc:  # the mission's refusal, in its words (not its key's)
            print(f"eva {args.command}: {str(exc).removeprefix(f'{key}: ')}", file=sys.stderr)
            return 1
        except TransportError as exc:
            print(f"eva {args.command}: {exc}{access_hint()}", file=sys.stderr)
            return 1
    if args.command in ("status", "alerts") and "acknowledged" not in answer:
        print(json.dumps(answer))
    else:
        print(_summary(args.command, answer))
    # ok=false: the order changed nothing (a pause of a paused mission, a release with no
    # lockdown): a script must be able to tell.
    return 1 if answer.get("ok") is False else 0


def _nobody_answers(args: argparse.Namespace) -> str:
    """Who should have answered: these commands talk to an executive, not a backend."""
    robot = args.robot
    if args.command in WATCHER_COMMANDS:
        return (
            f"no watcher of robot '{robot}' answers at {args.connect} "
            "(lockdown, release and alerts are served by eva watch --schedule)"
        )
    return (
        f"no mission of robot '{robot}' answers at {args.connect} "
        "(is eva run or eva watch running there, with this --control endpoint?)"
    )


def _request(args: argparse.Namespace, keys: Keys) -> tuple[str, dict[str, Any]]:
    """The key and the request of a command; ValueError for a bad argument."""
    request: dict[str, Any] = {"by": local_user()}
    command = args.command
    if command == "answer":
        request.update({"text": args.text, **({"qid": args.qid} if args.qid else {})})
    elif command == "goto":
        command, goto = _goto_request(args)
        request.update(goto)
    elif command == "lockdown":
        request["reason"] = args.reason
    elif command == "alerts" and args.ack is not None:
        command = "acknowledge"
        if args.ack != "all":
            if not args.ack.isdigit():
                raise ValueError(f"--ack '{args.ack[:40]}': expected an alert number or 'all'")
            request["id"] = int(args.ack)
    return keys.mission(command), request


def _goto_request(args: argparse.Namespace) -> tuple[str, dict[str, Any]]:
    """``eva goto X Y [YAW] [--replace]`` or ``eva goto --cancel``: the command and its
    request; ValueError for a bad combination or a number that is not finite."""
    import math

    values = [v for v in (args.x, args.y, args.yaw) if v is not None]
    if args.cancel:
        if values or args.replace:
            raise ValueError("--cancel takes no X Y and no --replace")
        return "goto_cancel", {}
    if len(values) < 2:
        raise ValueError("give the goal X Y [YAW] (or --cancel)")
    if not all(math.isfinite(v) for v in values):
        raise ValueError("X, Y and YAW must be finite numbers")
    return "goto", {"goal": values, **({"replace": True} if args.replace else {})}


def _publish_site(session: zenoh.Session, command: str, request: dict[str, Any]) -> int:
    """``--all``: the order goes on the site's lockdown key, for every watcher."""
    import time

    from eva_missions import protocol
    from eva_missions.lockdown import SITE_LOCKDOWN

    message = {**request, "lockdown": command == "lockdown", "robots": "*"}
    session.put(SITE_LOCKDOWN, protocol.encode(message))
    time.sleep(SITE_PUBLISH_WAIT_S)
    print(f"{command}: published on {SITE_LOCKDOWN} for every robot")
    return 0


def local_user() -> str:
    """Who runs this command, for the audit journal."""
    import getpass

    try:
        return f"local:{getpass.getuser()}"
    except (KeyError, OSError):
        return "local:unknown"


def wait_for_executive(session: zenoh.Session, keys: Keys, timeout_s: float) -> bool:
    """Give a fresh session up to ``timeout_s`` to learn of the executive (or watcher):
    a query sent before its declarations arrive finds no queryable. Whether it did."""
    from eva_missions.transport.liveliness import LivelinessWatch

    watch = LivelinessWatch(session, keys.executive_alive)
    try:
        return watch.wait_alive(timeout_s)
    finally:
        watch.close()


def _summary(command: str, answer: dict[str, Any]) -> str:
    answer = {k: v for k, v in answer.items() if k != "v"}
    return f"{command}: " + ", ".join(f"{k}={v}" for k, v in answer.items())
