"""Command line of the simulator backend process."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from eva_missions import protocol
from eva_missions.arg_types import output_file, seed, time_factor
from eva_missions.transport.config_file import add_zenoh_config_argument
from eva_missions.transport.session import (
    DEFAULT_ENDPOINT,
    check_exposed_listeners,
    link_failure,
    open_session,
    validate_endpoint,
)

if TYPE_CHECKING:
    import zenoh

    from sim_backend.world import World

PARENT_POLL_S = 0.5
DEFAULT_WORLD = Path(__file__).resolve().parent.parent / "worlds" / "vg12" / "world.yaml"


_factor_of_real_time = time_factor(1000.0)


def parse_speed(text: str) -> float | None:
    """``max`` (lockstep, as fast as the client) or a factor of real time up to 1000."""
    if text == "max":
        return None
    try:
        return _factor_of_real_time(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc}, or 'max' (lockstep)") from None


def add_sim_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default=str(DEFAULT_WORLD), help="world file or folder")
    parser.add_argument(
        "--listen",
        default=None,
        help=f"zenoh endpoint to listen on (default {DEFAULT_ENDPOINT}, none with --connect)",
    )
    parser.add_argument(
        "--connect",
        default=None,
        metavar="EP",
        help="a zenoh router to connect to instead (docs/deployment.md), with --zenoh-config",
    )
    add_zenoh_config_argument(parser)
    parser.add_argument(
        "--robot",
        default=None,
        help=f"robot name (key prefix; default {protocol.DEFAULT_ROBOT}); in a fleet world "
        "(robots:) run only this one of its robots",
    )
    parser.add_argument(
        "--robots",
        default=None,
        metavar="A,B,...",
        help="a fleet world's robots to run (default: all of them), in one process",
    )
    parser.add_argument(
        "--speed",
        type=parse_speed,
        default=1.0,
        help="real-time factor (default 1) or 'max' (lockstep)",
    )
    parser.add_argument("--seed", type=seed, default=0, help="random seed")
    parser.add_argument(
        "--truth", type=output_file, default=None, help="write ground truth JSON here at exit"
    )
    parser.add_argument(
        "--on-executive-lost",
        choices=("stop", "finish_goal"),
        default="stop",
        help="when the executive owning a goal disappears: stop the robot (default) or let "
        "the running goal finish",
    )
    parser.add_argument(
        "--sdk-motion",
        action="store_true",
        help="run rotate, circle and recovery in the backend SDK on velocity commands, as "
        "for a robot without them (tests of the SDK)",
    )
    parser.add_argument(
        "--test-services",
        action="store_true",
        help="also serve srv/kidnap (move the true robot), for tests of localisation",
    )
    parser.add_argument(
        "--exit-with-parent",
        action="store_true",
        help="stop when the process that started this one dies (embedded use)",
    )


def run(args: argparse.Namespace) -> int:
    # Imported here so that `--help` and argument errors stay fast.
    from eva_backend.server import BackendServer
    from sim_backend.driver import SimDriver
    from sim_backend.simulator import Simulation
    from sim_backend.world import WorldError, load_world  # numpy and cv2: not for --help

    # An empty endpoint is refused below, not taken for the default.
    given_listen, given_connect = args.listen is not None, args.connect is not None
    listen = [args.listen] if given_listen else [] if given_connect else [DEFAULT_ENDPOINT]
    connect = [args.connect] if given_connect else []
    try:
        if given_listen and given_connect:
            raise ValueError("--listen and --connect together: give one of them")
        for option, endpoints in (("--listen", listen), ("--connect", connect)):
            for endpoint in endpoints:
                try:
                    validate_endpoint(endpoint)
                except ValueError as exc:
                    raise ValueError(f"{option}: {exc}") from None
        check_exposed_listeners(listen)
        world = load_world(args.world)
        fleet_names = _fleet_names(args, world)
        robot = args.robot or protocol.DEFAULT_ROBOT
        protocol.check_robot_name(robot)
    except (WorldError, ValueError) as exc:
        print(f"eva sim: {exc}", file=sys.stderr)
        return 2
    if fleet_names is not None:
        return _run_fleet(args, world, fleet_names, listen, connect)
    driver = SimDriver(
        Simulation(world, seed=args.seed), args.truth, args.test_services, args.sdk_motion
    )
    driver.deadman_policy = args.on_executive_lost
    session = _open_session(listen, connect)
    if session is None:
        return 2
    with session:
        server = BackendServer(driver, session, robot, args.speed)
        _on_signals(server.stop, args)
        server.run()
    return 0


def _open_session(listen: list[str], connect: list[str]) -> zenoh.Session | None:
    """The simulator's session; None, with the reason on stderr, when it cannot open
    (a port in use, nobody to connect to)."""
    try:
        return open_session(listen=listen, connect=connect)
    except Exception as exc:  # zenoh raises ZError for a port in use and the like
        if not listen:
            print(f"eva sim: {link_failure(exc, connect)}", file=sys.stderr)
        else:
            print(f"eva sim: cannot listen on {listen[0]}: {link_failure(exc)}", file=sys.stderr)
        return None


def _fleet_names(args: argparse.Namespace, world: World) -> list[str] | None:
    """The robots of a fleet world to run (None: a single-robot world); ValueError (one
    line) for names the world lacks, --robots on a single-robot world, lockstep with
    several robots."""
    from sim_backend.fleet import check_fleet_speed

    if not world.robots:
        if args.robots is not None:
            raise ValueError(f"--robots: {world.path} has a single robot ('robot:', not 'robots:')")
        return None
    if args.robot is not None and args.robots is not None:
        raise ValueError("--robot and --robots together: give one of them")
    if args.robots is not None:
        names = [n.strip() for n in args.robots.split(",")]
        if not all(names) or len(set(names)) != len(names):
            raise ValueError(f"--robots '{args.robots}': names separated by commas, each once")
    else:
        names = [args.robot] if args.robot is not None else world.robot_names
    for name in names:
        if name not in world.robot_names:
            raise ValueError(
                f"--robot{'s' if args.robots else ''}: no robot '{name}' in {world.path} "
                f"(robots: {', '.join(world.robot_names)})"
            )
    check_fleet_speed(names, args.speed)
    return names


def _run_fleet(
    args: argparse.Namespace,
    world: World,
    names: list[str],
    listen: list[str],
    connect: list[str],
) -> int:
    """Every robot of ``names`` in one world, each its own backend (sim_backend.fleet)."""
    from eva_backend.server import BackendServer
    from sim_backend.fleet import Fleet, FleetDriver, FleetLoop

    fleet = Fleet(world, names, seed=args.seed)
    drivers = [FleetDriver(fleet, n, args.test_services, args.sdk_motion) for n in names]
    for driver in drivers:
        driver.deadman_policy = args.on_executive_lost
    session = _open_session(listen, connect)
    if session is None:
        return 2
    try:
        with session:
            if args.speed is None:  # one robot (check_fleet_speed): its srv/step steps all
                drivers[0].steps_fleet = True
                server = BackendServer(drivers[0], session, names[0], None)
                _on_signals(server.stop, args)
                server.run()
            else:
                loop = FleetLoop(fleet, drivers, session, args.speed)
                _on_signals(loop.stop, args)
                loop.run()
    finally:
        fleet.write_truth(args.truth)
    return 0


def _on_signals(stop: Callable[[], None], args: argparse.Namespace) -> None:
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop())
    if args.exit_with_parent:
        event = threading.Event()
        _watch_parent(event)

        def relay() -> None:
            event.wait()
            stop()

        threading.Thread(target=relay, name="parent-relay", daemon=True).start()


def _watch_parent(stop: threading.Event) -> None:
    """An embedded simulator must not outlive a killed executive (it runs in its own
    process group, so no terminal signal reaches it): stop when the parent is gone."""
    parent = os.getppid()

    def watch() -> None:
        while not stop.wait(PARENT_POLL_S):
            if os.getppid() != parent:
                stop.set()

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def main(argv: list[str] | None = None) -> int:
    from eva_missions.transport.config_file import ZenohConfigError
    from eva_missions.transport.session import use_zenoh_config

    parser = argparse.ArgumentParser(prog="eva sim", description="Run the 2D simulator backend.")
    add_sim_arguments(parser)
    args = parser.parse_args(argv)
    from eva_missions.transport.rpc import lockstep_spin_s

    try:
        use_zenoh_config(args.zenoh_config)  # only the option: an embedded simulator is private
        lockstep_spin_s()
    except (ZenohConfigError, ValueError) as exc:
        print(f"eva sim: {exc}", file=sys.stderr)
        return 2
    return run(args)
