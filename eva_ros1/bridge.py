"""``eva ros1-bridge``: a rospy node that serves a ROS 1 robot over the Eva protocol.

The node (:class:`~eva_ros1.driver.Ros1Driver`) runs on ``ROS_MASTER_URI``; the SDK's
:class:`~eva_backend.server.BackendServer` serves it on ``--listen``, free-running. When
the ROS master stops answering, the bridge withdraws its liveliness token and exits 1,
so that executives see ``backend_lost`` at once (not a robot that silently froze).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
from typing import TYPE_CHECKING

from eva_missions import protocol
from eva_missions.arg_types import time_factor
from eva_missions.transport.session import (
    DEFAULT_ENDPOINT,
    check_exposed_listeners,
    link_failure,
    validate_endpoint,
)

if TYPE_CHECKING:
    from eva_ros1.config import BridgeConfig

PROG = "eva ros1-bridge"
DEFAULT_MASTER = "http://localhost:11311"
MASTER_TIMEOUT_S = 2.0


def master_uri() -> str:
    return os.environ.get("ROS_MASTER_URI") or DEFAULT_MASTER


def add_bridge_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--robot", default=protocol.DEFAULT_ROBOT, help="robot name (key prefix)")
    parser.add_argument("--listen", default=DEFAULT_ENDPOINT, help="zenoh endpoint to listen on")
    parser.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="YAML file of ROS names and timeouts (default: TurtleBot3's)",
    )
    parser.add_argument(
        "--speed",
        type=time_factor(100.0),
        default=1.0,
        help="ROS time per wall second: 1 for a robot; the factor of a simulator that "
        "publishes /clock faster than real time (sets the loop period)",
    )


def run(args: argparse.Namespace) -> int:
    from eva_ros1.config import ConfigError, load_config
    from eva_ros1.master import master_reachable
    from eva_ros1.rosenv import require_ros

    try:
        protocol.check_robot_name(args.robot)
        validate_endpoint(args.listen)
        check_exposed_listeners([args.listen])  # a real robot: as guarded as the simulator
        config = with_node_name(load_config(args.config), args.robot)
    except (ConfigError, ValueError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    require_ros(PROG)
    uri = master_uri()
    if not master_reachable(uri, timeout_s=MASTER_TIMEOUT_S):
        print(
            f"{PROG}: no ROS master answers at ROS_MASTER_URI={uri} (start roscore)",
            file=sys.stderr,
        )
        return 2
    return _serve(args, config, uri)


def with_node_name(config: BridgeConfig, robot: str) -> BridgeConfig:
    """The default node name carries a robot name other than the default: ROS evicts a
    node whose name another takes, so a second robot's bridge started with the default
    name shut the first one down, and its mission."""
    from dataclasses import replace

    from eva_ros1.config import DEFAULTS

    if config.node_name != DEFAULTS.node_name or robot == protocol.DEFAULT_ROBOT:
        return config
    return replace(config, node_name=f"{DEFAULTS.node_name}_{robot}")


def _serve(args: argparse.Namespace, config: BridgeConfig, uri: str) -> int:
    import rospy

    from eva_backend.server import BackendServer
    from eva_missions.transport.session import open_session
    from eva_ros1.driver import Ros1Driver, StartupError
    from eva_ros1.master import MasterWatch

    rospy.init_node(config.node_name, disable_signals=True)
    driver = Ros1Driver(config)
    try:
        driver.wait_ready()
    except StartupError as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        rospy.signal_shutdown("no map")
        return 1
    try:
        session = open_session(listen=[args.listen])
    except Exception as exc:  # zenoh raises ZError for a port in use and the like
        print(f"{PROG}: cannot listen on {args.listen}: {link_failure(exc)}", file=sys.stderr)
        rospy.signal_shutdown("no zenoh")
        return 2
    with session:
        server = BackendServer(driver, session, args.robot, speed=args.speed)

        def master_lost() -> None:
            driver.master_lost = True
            server.stop_event.set()

        watch = MasterWatch(uri, master_lost, config.master_check_s)

        def on_signal(*_: object) -> None:
            signals.append(True)
            server.stop_event.set()

        signals: list[bool] = []
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, on_signal)
        # rospy shuts the node down when another registers under its name: stop serving
        # a robot this process no longer reaches.
        rospy.on_shutdown(server.stop_event.set)
        watch.start()
        print(
            f"{PROG}: serving robot '{args.robot}' on {args.listen} (ROS master {uri})",
            file=sys.stderr,
            flush=True,
        )
        try:
            server.run()
        finally:
            watch.stop()
    stopped_by_signal = bool(signals)
    replaced = rospy.is_shutdown() and not watch.lost
    rospy.signal_shutdown("eva ros1-bridge stopped")
    if replaced and not stopped_by_signal:
        print(
            f"{PROG}: rospy shut the node down (another node took the name '{config.node_name}'?)",
            file=sys.stderr,
        )
        return 1
    if watch.lost:
        print(
            f"{PROG}: the ROS master at {uri} stopped answering; backend withdrawn", file=sys.stderr
        )
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    add_bridge_arguments(parser)
    return run(parser.parse_args(argv))
