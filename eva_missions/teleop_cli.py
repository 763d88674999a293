"""``eva teleop``: drive the robot from the terminal, over Zenoh.

Keys (a TTY, one key at a time): up/down change the linear speed by a step, left/right
the angular speed (left turns counter-clockwise), space stops, ``t`` takes over or
releases (``teleop/takeover {active}``), ``q`` quits. From a pipe the same commands come
one character per line-buffered line: ``w``/``s``/``a``/``d``, space, ``t``, ``q``; the
end of input quits like ``q``.

Safety: while taken over the command is re-sent at a steady rate (10 Hz), so the
backend's dead-man (0.5 s) stops the robot when this process or its terminal goes
away. Quitting, Ctrl-C, SIGTERM and SIGHUP send a zero command and release first.
The takeover state is re-sent whenever the backend (re)appears as a subscriber, so a
``t`` typed before the link is up is not lost.

The tool is a zenoh client: ``--connect`` is a running executive's control endpoint
(the executive routes to its backend, embedded or not) or a backend's own endpoint.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from typing import Any

import zenoh
from rich.console import Console
from rich.live import Live
from rich.text import Text

from eva_missions import protocol
from eva_missions.monitor import KeyReader, open_client_session
from eva_missions.protocol import Keys
from eva_missions.transport.liveliness import LivelinessWatch
from eva_missions.transport.rpc import Inbox
from eva_missions.transport.session import DEFAULT_ENDPOINT, validate_endpoint

FLUSH_S = 0.3  # wall seconds for the final zero command and release to leave
IDLE_WAIT_S = 0.25  # wall seconds between screen refreshes while not taken over
# Without a terminal (a script) and without --duration, how long to wait for the endpoint
# before giving up (exit 1): nobody is there to press Ctrl-C.
SCRIPTED_WAIT_S = 10.0


@dataclass(frozen=True)
class Limits:
    """Speed steps and bounds (system brief: 0.125 m/s and 0.5 rad/s, up to 0.25 and 1.0)."""

    linear_step: float = 0.125
    angular_step: float = 0.5
    max_linear: float = 0.25
    max_angular: float = 1.0


@dataclass
class TeleopState:
    """The operator's command; ``press`` applies one key and returns False to quit."""

    limits: Limits
    linear: float = 0.0
    angular: float = 0.0
    active: bool = False  # taken over

    def press(self, key: str) -> bool:
        lim = self.limits
        if key in ("up", "down"):
            step = lim.linear_step if key == "up" else -lim.linear_step
            self.linear = _clamp(self.linear + step, lim.max_linear)
        elif key in ("left", "right"):
            step = lim.angular_step if key == "left" else -lim.angular_step
            self.angular = _clamp(self.angular + step, lim.max_angular)
        elif key == "stop":
            self.linear = self.angular = 0.0
        elif key == "t":
            self.active = not self.active
            # Taking over or releasing always starts from a standstill.
            self.linear = self.angular = 0.0
        return key != "q"


def _clamp(value: float, bound: float) -> float:
    # Rounded so that repeated steps land exactly on 0 and on the bounds.
    return round(min(bound, max(-bound, value)), 6)


class _Link:
    """Publishers of cmd_vel and takeover, the pose subscription, the backend's token."""

    def __init__(self, session: Any, keys: Keys) -> None:
        self.cmd_vel = session.declare_publisher(keys.cmd_vel)
        self.takeover = session.declare_publisher(keys.teleop_takeover)
        self.inbox = Inbox(session)
        self.inbox.listen("pose", keys.pose)
        self.backend = LivelinessWatch(session, keys.alive)
        self.pose: dict[str, Any] | None = None
        self._matched = False

    def send_takeover(self, active: bool) -> None:
        self.takeover.put(protocol.encode({"active": active}))

    def send_cmd(self, linear: float, angular: float) -> None:
        self.cmd_vel.put(protocol.encode({"linear": linear, "angular": angular}))

    def newly_matched(self) -> bool:
        """True once each time the backend's takeover subscriber (re)appears."""
        matched = bool(self.takeover.matching_status.matching)
        fresh = matched and not self._matched
        self._matched = matched
        return fresh

    def update(self) -> None:
        self.backend.poll()
        for _, sample in self.inbox.drain():
            try:
                self.pose = protocol.decode(sample.payload.to_bytes())
            except protocol.ProtocolError:
                continue

    def close(self) -> None:
        self.inbox.close()
        self.backend.close()
        self.cmd_vel.undeclare()
        self.takeover.undeclare()


class _Hangup(Exception):
    """SIGTERM or SIGHUP: leave like ``q`` (zero command, release)."""


@contextmanager
def _hangup_signals() -> Iterator[None]:
    def raise_hangup(signum: int, frame: object) -> None:
        raise _Hangup(signal.Signals(signum).name)

    previous = {s: signal.signal(s, raise_hangup) for s in (signal.SIGTERM, signal.SIGHUP)}
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def status_line(state: TeleopState, link: _Link, help_text: bool = True) -> Text:
    """One line: mode, command, pose, backend, and (on a terminal) the keys."""
    line = Text()
    line.append(" TELEOP " if state.active else " autonomy ", style=_mode_style(state.active))
    line.append(f"  v={state.linear:+.3f} m/s  w={state.angular:+.2f} rad/s  ")
    pose = link.pose
    if pose is not None:
        x, y, yaw = (float(pose.get(k, 0.0)) for k in ("x", "y", "yaw"))
        line.append(f"pose x={x:+.2f} y={y:+.2f} yaw={math.degrees(yaw):+.0f}°  ")
    else:
        line.append("pose -  ")
    if not link.backend.alive:
        line.append("no backend  ", style="bold red")
    if help_text:
        line.append("arrows drive, space stop, t take over/release, q quit", style="dim")
    return line


def _mode_style(active: bool) -> str:
    return "bold black on yellow" if active else "bold white on blue"


def teleop_command(
    robot: str,
    connect: str,
    rate_hz: float = 10.0,
    limits: Limits | None = None,
    duration: float | None = None,
) -> int:
    """Teleoperate ``robot`` through the backend at ``connect`` until ``q``.

    Sends ``cmd_vel`` every ``1 / rate_hz`` wall seconds while taken over. ``duration``
    (wall s) quits on its own, like ``q``. Exit status 0; 1 when no backend of ``robot``
    ever answered (nothing was driven); 2 for a bad argument.
    """
    try:
        keys = Keys(robot)
        validate_endpoint(connect)
        if not 0 < rate_hz <= 100:
            raise ValueError(f"rate {rate_hz:g} Hz must be in (0, 100]")
    except ValueError as exc:
        print(f"eva teleop: {exc}", file=sys.stderr)
        return 2
    state = TeleopState(limits or Limits())
    console = Console()
    session = _reach(connect, console, duration)
    if session is None:
        return 1
    with session:
        link = _Link(session, keys)
        try:
            with _hangup_signals(), KeyReader() as reader:
                _drive(state, link, reader, console, 1.0 / rate_hz, duration)
        except (KeyboardInterrupt, _Hangup, OSError):
            pass  # OSError: the terminal went away under the status line
        finally:
            if state.active:  # release: the robot stops now, not after the dead-man
                link.send_cmd(0.0, 0.0)
                link.send_takeover(False)
                state.press("t")  # released, from a standstill
            # Puts leave asynchronously (through a router, one hop more): let the last
            # command and release go before the session closes under them.
            time.sleep(FLUSH_S)
            link.close()
    try:
        console.print(status_line(state, link, help_text=False))
    except OSError:
        pass
    if not link.backend.seen:  # a wrong --robot or --connect: nothing was driven
        print(
            f"eva teleop: no backend of robot '{robot}' answered at {connect}: nothing was "
            "driven (check --robot and --connect)",
            file=sys.stderr,
        )
        return 1
    return 0


def _drive(
    state: TeleopState,
    link: _Link,
    reader: KeyReader,
    console: Console,
    period_s: float,
    duration: float | None,
) -> None:
    """The loop: keys, steady cmd_vel while taken over, the status line."""
    started = next_send = time.monotonic()
    shown = ""
    live = Live(status_line(state, link), console=console, auto_refresh=False)
    with live if console.is_terminal else nullcontext():
        while duration is None or time.monotonic() - started < duration:
            wait = max(0.0, next_send - time.monotonic()) if state.active else IDLE_WAIT_S
            was_active = state.active
            pressed = reader.read(wait)
            # q, the end of scripted input, or the terminal going away ends the loop, but
            # only after a takeover change typed with it ("t" then "q") has been sent
            go_on = all(state.press(key) for key in pressed) and not reader.eof
            link.update()
            if state.active != was_active or link.newly_matched():
                link.send_takeover(state.active)
            if not go_on:
                return
            now = time.monotonic()
            if state.active and (now >= next_send or pressed):
                link.send_cmd(state.linear, state.angular)
                next_send = max(next_send + period_s, now)  # steady, no burst after a stall
            line = status_line(state, link, help_text=console.is_terminal)
            if console.is_terminal:
                live.update(line, refresh=True)
            elif pressed and line.plain.split("pose")[0] != shown:
                shown = line.plain.split("pose")[0]  # a log line per change of command
                console.print(line)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="eva teleop", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=protocol.DEFAULT_ROBOT, help="robot name")
    parser.add_argument("--connect", default=DEFAULT_ENDPOINT, help="the backend's endpoint")
    parser.add_argument("--rate", type=float, default=10.0, help="cmd_vel rate in Hz")
    parser.add_argument("--duration", type=float, default=None, help="quit after this many s")
    args = parser.parse_args(argv)
    return teleop_command(args.robot, args.connect, args.rate, duration=args.duration)


def _reach(connect: str, console: Console, duration: float | None) -> zenoh.Session | None:
    """Open the client session, saying so while the endpoint does not answer yet; a
    script's teleop (stdin not a terminal) gives up after SCRIPTED_WAIT_S, with a line."""
    started = time.monotonic()
    told = False
    limit = duration if duration is not None or sys.stdin.isatty() else SCRIPTED_WAIT_S

    def give_up() -> bool:
        nonlocal told
        if not told:
            console.print(f"eva teleop: waiting for {connect} (Ctrl-C to quit)")
            told = True
        return limit is not None and time.monotonic() - started > limit

    try:
        session = open_client_session(connect, give_up)
    except KeyboardInterrupt:
        return None
    if session is None:
        print(f"eva teleop: nothing answers at {connect} after {limit:g} s", file=sys.stderr)
    return session


if __name__ == "__main__":
    raise SystemExit(main())
