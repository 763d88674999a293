"""``eva monitor``: a live terminal view of a running mission, over Zenoh.

The view subscribes to what a running executive publishes (``mission/tree``,
``mission/status``, ``mission/alarm``, the ``mission/alive`` token) and to the backend's
``pose`` and ``battery``, which the executive routes to us as a zenoh peer. It never
queries anything, so a missing or vanished executive or backend only changes the
header ("waiting for a mission...", "mission ended", "no executive"); the monitor
keeps waiting until ``q``, Ctrl-C or ``duration`` wall seconds.

``KeyReader`` is shared with ``eva teleop``: keys from a TTY in cbreak mode (the
terminal is restored on exit whatever happens), or whole lines from a pipe.
"""

from __future__ import annotations

import argparse
import os
import re
import select
import sys
import termios
import threading
import time
import tty
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import IO, Any

import zenoh
from rich.console import Console, Group, RenderableType
from rich.live import Live
from rich.panel import Panel
from rich.table import Table
from rich.text import Text
from rich.tree import Tree

from eva_missions import protocol
from eva_missions.language.errors import printable
from eva_missions.protocol import Keys
from eva_missions.remote import DEFAULT_CONTROL_ENDPOINT
from eva_missions.signals import cancel_on_signals, restore_signals
from eva_missions.transport.liveliness import LivelinessWatch
from eva_missions.transport.rpc import Inbox
from eva_missions.transport.session import open_config, session_config, validate_endpoint

STATUS_STYLES = {"RUNNING": "bold yellow", "SUCCESS": "green", "FAILURE": "bold red"}
MAX_ALARMS = 5
REFRESH_S = 0.25  # wall seconds between screen refreshes
HEARTBEAT_S = 1.0  # wall seconds between "an operator is watching" messages
RETRY_S = 0.5  # wall seconds between attempts to reach a tool's endpoint
CLIENT_OPEN_TIMEOUT_MS = 1000  # a client open that finds no endpoint fails then (and is retried)
NO_EXECUTIVE_AFTER_S = 2.0  # grace for the first link before saying "no executive"
ONCE_WAIT_S = 5.0

# Terminal escape sequences of the arrow keys (normal and application cursor mode).
_ARROWS = {"A": "up", "B": "down", "C": "right", "D": "left"}
_TOKEN = re.compile(r"\x1b[\[O][0-9;]*[A-Za-z~]|\x1b|.", re.S)
# Line mode (stdin is a pipe): one character per key, so that scripts can type them.
_LINE_KEYS = {"w": "up", "s": "down", "a": "left", "d": "right", " ": "stop"}


# A tool often starts before the executive (or a new mission) listens: retry the link
# every 0.1..0.5 s instead of zenoh's default back-off (up to 4 s), so that the first
# tree, which is published only at changes, is not missed.
_FAST_RETRY = '{"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 1.5}'


def open_tool_session(connect: str, mode: str = "peer") -> zenoh.Session:
    """A session to ``connect`` that re-links quickly when its peer (re)appears.

    ``peer`` (the monitor) opens at once, whether or not anyone listens there.
    ``client`` (teleop) reaches, through an executive's control endpoint (a zenoh
    router), the backend behind it as well; it can only open once that endpoint
    answers, so ``open_client_session`` retries.
    """
    config = session_config(connect=[connect], mode=mode)
    config.insert_json5("connect/retry", _FAST_RETRY)
    if mode == "client":  # fail the open after a while, for the caller's give_up to run
        config.insert_json5("connect/timeout_ms", str(CLIENT_OPEN_TIMEOUT_MS))
        config.insert_json5("connect/exit_on_failure", "true")
    return open_config(config, [connect])


def open_client_session(connect: str, give_up: Callable[[], bool]) -> zenoh.Session | None:
    """Open a client session to ``connect``, retrying every RETRY_S until ``give_up()``."""
    while True:
        try:
            return open_tool_session(connect, mode="client")
        except zenoh.ZError:
            if give_up():
                return None
            time.sleep(RETRY_S)


# -- keys --------------------------------------------------------------------------------------
class KeyReader:
    """Keys from stdin: single keys in cbreak mode on a TTY, else line by line.

    Key names: ``up``, ``down``, ``left``, ``right``, ``stop`` (space), or the character
    itself (``q``, ``t``, ...). ``w``/``a``/``s``/``d`` are the arrows in both modes.
    Use as a context manager: the terminal's attributes are restored on exit.
    """

    def __init__(self, stream: IO[str] | None = None) -> None:
        stream = sys.stdin if stream is None else stream
        try:
            self.fd: int | None = stream.fileno()
        except (OSError, ValueError, AttributeError):
            self.fd = None  # e.g. pytest's captured stdin
        self.tty = self.fd is not None and os.isatty(self.fd)
        self.eof = self.fd is None
        self._saved: list[Any] | None = None
        self._partial = ""

    def __enter__(self) -> KeyReader:
        if self.tty and self.fd is not None:
            self._saved = termios.tcgetattr(self.fd)
            # Keys one at a time, no echo; Ctrl-C still interrupts. TCSANOW, not the default
            # TCSAFLUSH: keys typed while the tool was starting are kept, not thrown away.
            tty.setcbreak(self.fd, termios.TCSANOW)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._saved is not None and self.fd is not None:
            try:
                termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            except termios.error:
                pass  # the terminal is gone: nothing left to restore
            self._saved = None

    def read(self, timeout_s: float) -> list[str]:
        """Keys that arrive within ``timeout_s`` (an empty list when none does).

        Returns at once after end of input: callers wait on something else then.
        """
        if self.eof or self.fd is None:
            return []
        ready, _, _ = select.select([self.fd], [], [], max(0.0, timeout_s))
        if not ready:
            return []
        try:
            data = os.read(self.fd, 1024)
        except OSError:  # EIO: the terminal went away
            data = b""
        if not data:
            self.eof = True
            return []
        text = data.decode(errors="replace")
        return self._tty_keys(text) if self.tty else self._line_keys(text)

    @staticmethod
    def _tty_keys(text: str) -> list[str]:
        keys = []
        for token in _TOKEN.findall(text):
            if token.startswith("\x1b") and len(token) > 1:
                keys.append(_ARROWS.get(token[-1], token))
            else:
                keys.append(_LINE_KEYS.get(token.lower(), token.lower()))
        return keys

    def _line_keys(self, text: str) -> list[str]:
        *lines, self._partial = (self._partial + text).split("\n")
        return [_LINE_KEYS.get(c.lower(), c.lower()) for line in lines for c in line.rstrip("\r")]


# -- state -------------------------------------------------------------------------------------
@dataclass
class MonitorState:
    """What the monitor has heard; ``apply`` folds in one message."""

    tree: dict[str, Any] | None = None
    status: dict[str, Any] | None = None
    pose: dict[str, Any] | None = None
    battery: dict[str, Any] | None = None
    alarms: OrderedDict[tuple[str, Any], dict[str, Any]] = field(default_factory=OrderedDict)
    executive_alive: bool = False
    executive_seen: bool = False
    executive_lost: bool = False
    backend_alive: bool = False
    backend_lost: bool = False
    bad_messages: int = 0

    def apply(self, name: str, message: dict[str, Any]) -> None:
        if name == "tree":
            self.tree = message.get("tree")
        elif name == "status":
            self.status = message
        elif name == "pose":
            self.pose = message
        elif name == "battery":
            self.battery = message
        elif name == "alarm":
            # One row per alarm: later messages of the same alarm update its state.
            key = (str(message.get("detector")), message.get("raised_at"))
            self.alarms.pop(key, None)
            self.alarms[key] = message
            while len(self.alarms) > MAX_ALARMS:
                self.alarms.popitem(last=False)

    def new_mission(self) -> None:
        """A (new) executive appeared: forget the previous mission's tree and status."""
        self.tree = self.status = None
        self.alarms.clear()


def _feeds(keys: Keys) -> dict[str, str]:
    return {
        "tree": keys.mission("tree"),
        "status": keys.mission("status"),
        "alarm": keys.mission("alarm"),
        "pose": keys.pose,
        "battery": keys.battery,
    }


# -- rendering ---------------------------------------------------------------------------------
def render(state: MonitorState, endpoint: str, waited_s: float) -> RenderableType:
    """The whole screen: header, tree, skill/robot table and alarms."""
    parts: list[RenderableType] = [_header(state, endpoint, waited_s)]
    if state.tree is not None:
        parts.append(Panel(_tree(state.tree), title="tree", title_align="left"))
    elif state.status is not None:
        # The executive publishes the tree at each change only: wait for the next one.
        parts.append(Text("tree: until the next node change...", style="dim"))
    parts.append(_robot_table(state))
    if state.alarms:
        parts.append(_alarm_table(state))
    parts.append(Text("q quit", style="dim"))
    return Group(*parts)


def _header(state: MonitorState, endpoint: str, waited_s: float) -> RenderableType:
    lines = Text()
    if state.executive_alive and state.status is not None:
        status = state.status
        lines.append(f"mission {printable(status.get('mission', '?'))}", style="bold")
        lines.append(
            f"  {printable(status.get('state', '?'))}", style=_state_style(status.get("state"))
        )
        lines.append(f"  t={_num(status.get('t'), '.1f')} s")
    elif state.executive_lost and not state.executive_alive:
        name = (state.status or {}).get("mission")
        lines.append("mission ended" + (f": {printable(name)}" if name else ""), style="bold")
        lines.append("  waiting for a mission...", style="dim")
    else:
        lines.append("waiting for a mission...", style="bold")
        if not state.executive_alive and waited_s >= NO_EXECUTIVE_AFTER_S:
            lines.append(f"  no executive at {endpoint}", style="red")
    return Panel(lines, title="eva monitor", title_align="left")


def _state_style(state: Any) -> str:
    return {"running": "yellow", "paused": "cyan"}.get(str(state), "")


def _node_label(node: dict[str, Any]) -> Text:
    status = str(node.get("status", "INVALID"))
    # Names come from the mission file: escaped, and Text (not markup) so '[red]' is literal.
    label = Text(printable(node.get("name", "?")), style=STATUS_STYLES.get(status, "dim"))
    label.append(printable(f"  {node.get('type', '')} {status}"), style="dim")
    return label


def _tree(root: dict[str, Any]) -> Tree:
    tree = Tree(_node_label(root))
    stack = [(tree, root)]
    while stack:
        branch, node = stack.pop()
        for child in node.get("children") or []:
            stack.append((branch.add(_node_label(child)), child))
    return tree


def _robot_table(state: MonitorState) -> Table:
    table = Table.grid(padding=(0, 2))
    table.add_column(style="bold")
    table.add_column()
    status = state.status or {}
    skill = status.get("active_skill")
    table.add_row("active skill", Text(printable(skill), style="yellow") if skill else Text("-"))
    feedback = status.get("feedback") or {}
    if feedback:
        text = ", ".join(f"{k}={_short(v)}" for k, v in feedback.items())
        table.add_row("feedback", Text(printable(text)))
    table.add_row("pose", _pose_text(state))
    table.add_row("battery", _battery_text(state))
    table.add_row("teleop", "taken over" if status.get("teleop") else "-")
    for question in status.get("questions") or []:
        table.add_row(
            f"question {printable(question.get('qid', '?'))}",
            Text(printable(question_text(question)), style="bold magenta"),
        )
    if state.backend_alive or state.backend_lost:  # only where the backend's own data reach us
        backend = "ok" if state.backend_alive else "gone"
        table.add_row("backend", Text(backend, style="" if state.backend_alive else "red"))
    return table


def question_text(question: dict[str, Any]) -> str:
    """An open question in one line: text, options, default and time left (or why held)."""
    options = "/".join(str(o) for o in question.get("options") or [])
    text = f"{question.get('question', '')} [{options}] default {question.get('default')}"
    remaining = question.get("remaining_s")
    if isinstance(remaining, (int, float)):
        text += f" in {remaining:.0f} s"
    if question.get("held"):
        text += f" (held: {question['held']})"
    return text + f"  -> eva answer --qid {question.get('qid')} ANSWER"


def _pose_text(state: MonitorState) -> str:
    if state.pose is not None:
        x, y, yaw = (state.pose.get(k) for k in ("x", "y", "yaw"))
    elif state.status and isinstance(state.status.get("pose"), list):
        x, y, yaw = (list(state.status["pose"]) + [None, None, None])[:3]
    else:
        return "-"
    return f"x={_num(x, '+.2f')} m  y={_num(y, '+.2f')} m  yaw={_num(yaw, '+.2f')} rad"


def _battery_text(state: MonitorState) -> str:
    if state.battery is not None:
        level, charging = state.battery.get("level"), state.battery.get("charging")
    else:
        level, charging = (state.status or {}).get("battery"), False
    if not isinstance(level, (int, float)):
        return "-"
    return f"{100 * level:.0f} %" + (" (charging)" if charging else "")


def _alarm_table(state: MonitorState) -> Table:
    table = Table(title="alarms", title_justify="left", expand=False)
    for column in ("detector", "level", "raised at", "state", "outcome"):
        table.add_column(column)
    for alarm in reversed(state.alarms.values()):  # newest first
        outcome = alarm.get("outcome")
        styles = {"confirmed": "red", "dismissed": "green", "failed": "bold red"}
        style = styles.get(outcome, "") if isinstance(outcome, str) else ""
        table.add_row(
            Text(printable(alarm.get("detector", "?"))),
            _num(alarm.get("level"), ".1f"),
            _num(alarm.get("raised_at"), ".1f"),
            Text(printable(alarm.get("state", ""))),
            Text(printable(outcome or "-"), style=style),
        )
    return table


def _num(value: Any, spec: str) -> str:
    return format(value, spec) if isinstance(value, (int, float)) else "-"


def _short(value: Any) -> str:
    return format(value, ".2f") if isinstance(value, float) else str(value)


# -- the command -------------------------------------------------------------------------------
class _Feed:
    """Subscriptions and liveliness watches of one robot; closed deterministically."""

    def __init__(self, session: Any, keys: Keys) -> None:
        self.inbox = Inbox(session)
        for name, key in _feeds(keys).items():
            self.inbox.listen(name, key)
        self.executive = LivelinessWatch(session, keys.executive_alive)
        self.backend = LivelinessWatch(session, keys.alive)
        self._pending: tuple[str, Any] | None = None
        # An operator station is watching: the mission's comms guard counts on this.
        self._heartbeat = session.declare_publisher(keys.mission("heartbeat"))
        self._beat_at = 0.0

    def wait(self, reader: KeyReader | None, timeout_s: float) -> list[str]:
        """Keys pressed within ``timeout_s``; without input, wait for a message instead."""
        if reader is not None and not reader.eof:
            return reader.read(timeout_s)
        if self._pending is None:
            self._pending = self.inbox.get(timeout_s)  # kept for the next ``update``
        return []

    def update(self, state: MonitorState) -> None:
        """Fold every message received since the last call into ``state``."""
        if time.monotonic() - self._beat_at >= HEARTBEAT_S:
            self._beat_at = time.monotonic()
            self._heartbeat.put(protocol.encode({"tool": "monitor"}))
        was_alive = state.executive_alive
        state.executive_alive = self.executive.poll()
        if state.executive_alive and not was_alive and state.executive_lost:
            state.new_mission()
        state.executive_seen, state.executive_lost = self.executive.seen, self.executive.lost
        state.backend_alive, state.backend_lost = self.backend.poll(), self.backend.lost
        items = list(self.inbox.drain())
        if self._pending is not None:
            items.insert(0, self._pending)
            self._pending = None
        for name, sample in items:
            try:
                state.apply(name, protocol.decode(sample.payload.to_bytes()))
            except protocol.ProtocolError:
                state.bad_messages += 1

    def close(self) -> None:
        self.inbox.close()
        self.executive.close()
        self.backend.close()
        self._heartbeat.undeclare()


def monitor_command(
    robot: str, connect: str, once: bool = False, duration: float | None = None
) -> int:
    """Show the mission running behind ``connect`` until ``q``, Ctrl-C or ``duration`` s.

    ``once`` prints a single frame (after the first status, or ``duration`` / 5 s
    without one) instead of the live view. Exit status 0; 1 when ``once`` heard no
    mission (a script asking must be able to tell); 2 for a bad argument.
    """
    try:
        keys = Keys(robot)
        validate_endpoint(connect)
    except ValueError as exc:
        print(f"eva monitor: {exc}", file=sys.stderr)
        return 2
    console = Console()
    # Ctrl-C (and SIGTERM) only ask the loop to stop: a KeyboardInterrupt raised inside a
    # Zenoh call could leave the session unable to close (once seen as a monitor that did
    # not exit within 5 s of Ctrl-C on a loaded machine).
    stop = threading.Event()
    previous = cancel_on_signals(stop.set)
    heard = True
    try:
        with open_tool_session(connect) as session:
            feed = _Feed(session, keys)
            try:
                if once:
                    heard = _once(feed, console, connect, duration, stop)
                else:
                    _live(feed, console, connect, duration, stop)
            finally:
                feed.close()
    except zenoh.ZError as exc:  # a client session (--zenoh-config) that cannot link
        print(f"eva monitor: {exc}", file=sys.stderr)
        return 1
    except OSError:
        pass  # the terminal went away
    finally:
        restore_signals(previous)
    return 0 if heard else 1


def _once(
    feed: _Feed, console: Console, endpoint: str, duration: float | None, stop: threading.Event
) -> bool:
    """Print one frame; whether a mission's status was heard for it."""
    state = MonitorState()
    started = time.monotonic()
    limit = ONCE_WAIT_S if duration is None else duration
    while (
        not stop.is_set()
        and time.monotonic() - started < limit
        and (state.status is None or state.tree is None)
    ):
        feed.wait(None, REFRESH_S)
        feed.update(state)
    console.print(render(state, endpoint, time.monotonic() - started))
    return state.status is not None


def _live(
    feed: _Feed, console: Console, endpoint: str, duration: float | None, stop: threading.Event
) -> None:
    state = MonitorState()
    started = time.monotonic()
    with (
        KeyReader() as reader,
        Live(render(state, endpoint, 0.0), console=console, auto_refresh=False) as live,
    ):
        while not stop.is_set() and (duration is None or time.monotonic() - started < duration):
            if "q" in feed.wait(reader, REFRESH_S) or stop.is_set():
                break
            feed.update(state)
            live.update(render(state, endpoint, time.monotonic() - started), refresh=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="eva monitor", description=__doc__.splitlines()[0])
    parser.add_argument("--robot", default=protocol.DEFAULT_ROBOT, help="robot name")
    parser.add_argument(
        "--connect", default=DEFAULT_CONTROL_ENDPOINT, help="the executive's control endpoint"
    )
    parser.add_argument("--duration", type=float, default=None, help="quit after this many s")
    parser.add_argument("--once", action="store_true", help="print one frame and exit")
    args = parser.parse_args(argv)
    return monitor_command(args.robot, args.connect, once=args.once, duration=args.duration)


if __name__ == "__main__":
    raise SystemExit(main())
