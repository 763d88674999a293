"""``eva router``: a zenoh router that relays between Eva processes on several machines.

Backends, executives and operator tools connect to it as zenoh clients (``mode:
"client"`` in their ``--zenoh-config``), and routers connect to each other (an onshore
router to the platform's). Its ``--zenoh-config`` holds the TLS certificate, the user
dictionary and the access control rules (``docs/deployment.md``). It listens on
loopback unless told otherwise, and a listener that other machines can reach must be
``tls/`` with authentication. It runs until SIGINT or SIGTERM and then closes its
session. No zenohd is needed; where one is installed, the same file works for it.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from eva_missions.exit_status import EXIT_BAD_INPUT, EXIT_OK
from eva_missions.transport.session import (
    DEFAULT_ENDPOINT,
    check_exposed_listeners,
    link_failure,
    open_session,
    validate_endpoint,
    zenoh_settings,
)


def add_router_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--listen",
        action="append",
        default=None,
        metavar="EP",
        help=f"endpoint to listen on, repeatable (default {DEFAULT_ENDPOINT}); one other "
        "machines can reach must be tls/ with --zenoh-config's users",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="another router to link to (the onshore router to the platform's), repeatable",
    )


def router_command(args: argparse.Namespace) -> int:
    """Route until SIGINT or SIGTERM; 0 then, 2 for bad input."""
    listen: list[str] = args.listen or [DEFAULT_ENDPOINT]
    connect: list[str] = args.connect
    try:
        for endpoint in (*listen, *connect):
            validate_endpoint(endpoint)
        check_exposed_listeners(listen)
    except ValueError as exc:
        print(f"eva router: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in _SIGNALS}
    try:
        try:
            session = open_session(listen=listen, connect=connect, mode="router")
        except Exception as exc:  # noqa: BLE001 - zenoh's ZError (a port in use, a bad key)
            print(
                f"eva router: cannot listen on {', '.join(listen)}: {link_failure(exc)}",
                file=sys.stderr,
            )
            return EXIT_BAD_INPUT
        with session:
            settings = zenoh_settings()
            config = f" with {settings.path}" if settings is not None else ""
            print(
                f"eva router: listening on {', '.join(listen)}"
                + (f", linking to {', '.join(connect)}" if connect else "")
                + f"{config} (zenoh id {session.zid()})",
                flush=True,
            )
            while not stop.wait(0.5):
                pass
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    print("eva router: stopped", flush=True)
    return EXIT_OK


_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m eva_missions.router``: the same as ``eva router``."""
    from eva_missions.transport.config_file import (
        ZenohConfigError,
        add_zenoh_config_argument,
        resolve_path,
    )
    from eva_missions.transport.session import use_zenoh_config

    parser = argparse.ArgumentParser(prog="eva router", description=__doc__.splitlines()[0])
    add_router_arguments(parser)
    add_zenoh_config_argument(parser)
    args = parser.parse_args(argv)
    try:
        use_zenoh_config(resolve_path(args.zenoh_config))
    except ZenohConfigError as exc:
        print(f"eva router: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return router_command(args)


if __name__ == "__main__":
    raise SystemExit(main())
