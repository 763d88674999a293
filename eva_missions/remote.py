"""Small commands for a running mission, over Zenoh: pause, resume, cancel, status, answer, goto."""

from __future__ import annotations

import argparse
import json
import sys

from eva_missions.protocol import Keys
from eva_missions.transport.errors import TransportError
from eva_missions.transport.rpc import RpcClient
from eva_missions.transport.session import open_session, validate_endpoint

DEFAULT_CONTROL_ENDPOINT = "tcp/127.0.0.1:7448"
REMOTE_COMMANDS = ("pause", "resume", "cancel", "status", "answer", "goto", "capture")


def add_remote_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default="eva", help="robot name")
    parser.add_argument(
        "--connect", default=DEFAULT_CONTROL_ENDPOINT, help="the executive's control endpoint"
    )
    parser.add_argument("--timeout", type=float, default=3.0, help="seconds to wait for an answer")


def remote_command(args: argparse.Namespace) -> int:
    try:
        keys = Keys(args.robot)
        validate_endpoint(args.connect)
    except ValueError as exc:
        print(f"eva {args.command}: {exc}", file=sys.stderr)
        return 2
    request: dict = {}
    if args.command == "answer":
        request = {"text": args.text, **({"qid": args.qid} if args.qid else {})}
    elif args.command == "goto":
        request = {"goal": [args.x, args.y] + ([args.yaw] if args.yaw is not None else [])}
    with open_session(connect=[args.connect]) as session:
        _wait_for_executive(session, keys, min(args.timeout, 2.0))
        try:
            answer = RpcClient(session, args.timeout).call(keys.mission(args.command), request)
        except TransportError as exc:
            print(f"eva {args.command}: {exc}", file=sys.stderr)
            return 1
    print(json.dumps(answer) if args.command == "status" else _summary(args.command, answer))
    return 0


def _wait_for_executive(session, keys: Keys, timeout_s: float) -> None:
    """Give the fresh session a moment to learn the executive's queryables."""
    from eva_missions.transport.liveliness import LivelinessWatch

    watch = LivelinessWatch(session, keys.executive_alive)
    try:
        watch.wait_alive(timeout_s)
    finally:
        watch.close()


def _summary(command: str, answer: dict) -> str:
    answer = {k: v for k, v in answer.items() if k != "v"}
    return f"{command}: " + ", ".join(f"{k}={v}" for k, v in answer.items())
