"""``eva monitor`` in a pseudo-terminal against a real ``eva run`` over zenoh."""

from __future__ import annotations

import fcntl
import os
import re
import select
import struct
import subprocess
import sys
import termios
import time
from pathlib import Path

import pytest
from conftest import ROOT, STALL_GRACE

from eva_missions.monitor import KeyReader, MonitorState, render
from eva_missions.transport.session import free_loopback_endpoint

ANSI = re.compile(r"\x1b\[[0-?]*[ -/]*[@-~]|\x1b[()][0-9A-Za-z]|\x1b[=>78]")


class PtyProcess:
    """A child whose stdin/stdout are a pseudo-terminal (its controlling terminal)."""

    def __init__(self, args: list[str], rows: int = 50, cols: int = 120) -> None:
        self.master, self.slave = os.openpty()
        fcntl.ioctl(self.slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        self.attrs = termios.tcgetattr(self.slave)
        self.raw = ""
        self.process = subprocess.Popen(
            args,
            stdin=self.slave,
            stdout=self.slave,
            stderr=self.slave,
            cwd=ROOT,
            env={**os.environ, "TERM": "xterm-256color"},
            start_new_session=True,
            # The pty becomes the controlling terminal, so that Ctrl-C raises SIGINT.
            preexec_fn=lambda: fcntl.ioctl(0, termios.TIOCSCTTY, 0),
        )

    def pump(self, timeout_s: float) -> None:
        ready, _, _ = select.select([self.master], [], [], timeout_s)
        if ready:
            try:
                self.raw += os.read(self.master, 65536).decode(errors="replace")
            except OSError:
                pass

    @property
    def text(self) -> str:
        return ANSI.sub("", self.raw)

    def wait_for(self, pattern: str, timeout_s: float, since: int = 0) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if re.search(pattern, self.text[since:]):
                return True
            self.pump(0.1)
        return bool(re.search(pattern, self.text[since:]))

    def send(self, data: bytes) -> None:
        os.write(self.master, data)

    def wait_exit(self, timeout_s: float) -> int | None:
        deadline = time.monotonic() + timeout_s
        while self.process.poll() is None and time.monotonic() < deadline:
            self.pump(0.1)
        return self.process.poll()

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        os.close(self.master)
        os.close(self.slave)


def _monitor(endpoint: str) -> PtyProcess:
    return PtyProcess([sys.executable, "-m", "eva_missions.monitor", "--connect", endpoint])


def test_monitor_shows_the_live_tree_and_skill_then_quits_on_q(tmp_path: Path) -> None:
    endpoint = free_loopback_endpoint()
    # The monitor first, so that it sees the first tree (published at changes only).
    monitor = _monitor(endpoint)
    stderr = tmp_path / "run.stderr"
    with stderr.open("w") as log:
        run = subprocess.Popen(
            [sys.executable, "-m", "eva_missions.cli", "run", "missions/route.yaml"]
            + ["--speed", "2", "--control", endpoint, "--report", str(tmp_path / "report")]
            + ["--max-time", "8", *STALL_GRACE],
            cwd=ROOT,
            stdout=subprocess.DEVNULL,
            stderr=log,
        )
    try:
        assert monitor.wait_for(r"waiting for a mission\.\.\.", 10), monitor.text[-2000:]
        running = monitor.wait_for(r"mission route\s+running", 30)
        assert running, monitor.text[-1000:] + stderr.read_text()
        assert monitor.wait_for(r"sequence\s+Sequence RUNNING", 5), monitor.text[-2000:]
        assert monitor.wait_for(r"follow_route\s+FollowRoute RUNNING", 5)
        assert monitor.wait_for(r"active skill\s+follow_route", 5), monitor.text[-2000:]
        assert monitor.wait_for(r"checkpoint=1/8", 5)
        assert monitor.wait_for(r"pose\s+x=[+-]\d\.\d\d m", 5)
        # The run ends after 8 sim s: the monitor says so and keeps waiting.
        assert run.wait(30) == 1
        assert monitor.wait_for(r"mission ended: route", 10), monitor.text[-2000:]
        assert monitor.process.poll() is None
        monitor.send(b"q")
        assert monitor.wait_exit(5) == 0
        assert "Traceback" not in monitor.text
        # cbreak mode was undone: the terminal is as before.
        assert termios.tcgetattr(monitor.slave)[3] == monitor.attrs[3]
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        monitor.close()


@pytest.mark.parametrize("how", ["ctrl-c", "sigterm"])
def test_monitor_without_executive_waits_and_leaves_on_ctrl_c(how: str) -> None:
    """Ctrl-C and SIGTERM end the monitor through its normal clean-up (exit 0, terminal
    restored, no traceback): the signal only asks the loop to stop."""
    monitor = _monitor(free_loopback_endpoint())
    try:
        assert monitor.wait_for(r"no executive at tcp/127\.0\.0\.1:\d+", 10), monitor.text
        assert "waiting for a mission..." in monitor.text
        if how == "ctrl-c":
            monitor.send(b"\x03")  # Ctrl-C through the terminal: SIGINT
        else:
            monitor.process.terminate()
        assert monitor.wait_exit(10) == 0, monitor.text[-1000:]
        assert "Traceback" not in monitor.text
        assert termios.tcgetattr(monitor.slave)[3] == monitor.attrs[3]
    finally:
        monitor.close()


def _monitor_of_nobody(*args: str) -> subprocess.CompletedProcess[str]:
    """``eva monitor`` without a terminal, on an endpoint nobody serves."""
    return subprocess.run(
        [sys.executable, "-m", "eva_missions.monitor", "--connect", free_loopback_endpoint()]
        + list(args),
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=20,
    )


def test_monitor_without_a_terminal_prints_a_frame_and_leaves_after_duration() -> None:
    result = _monitor_of_nobody("--duration", "1.5")
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    assert "waiting for a mission..." in result.stdout


def test_render_colours_node_states_and_lists_the_latest_alarms() -> None:
    from rich.console import Console

    state = MonitorState(executive_alive=True, executive_seen=True)
    state.apply("status", {"mission": "patrol", "state": "running", "t": 3.0})
    state.apply(
        "tree",
        {
            "tree": {
                "name": "root",
                "type": "Sequence",
                "status": "RUNNING",
                "children": [
                    {"name": "done", "type": "Goto", "status": "SUCCESS", "children": []},
                    {"name": "bad", "type": "Goto", "status": "FAILURE", "children": []},
                    {"name": "later", "type": "Goto", "status": "INVALID", "children": []},
                ],
            }
        },
    )
    for i in range(7):  # more than the five shown; a repeated alarm updates its row
        state.apply("alarm", {"detector": f"d{i}", "level": 20.0 + i, "raised_at": float(i)})
    update = {"detector": "d6", "raised_at": 6.0, "level": 26.0, "outcome": "confirmed"}
    state.apply("alarm", update)
    console = Console(width=100, force_terminal=True, color_system="truecolor")
    with console.capture() as capture:
        console.print(render(state, "tcp/127.0.0.1:1", 0.0))
    out = capture.get()
    plain = ANSI.sub("", out)
    assert "mission patrol" in plain
    assert [f"d{i}" in plain for i in range(7)] == [False, False, True, True, True, True, True]
    assert plain.count("confirmed") == 1
    # RUNNING bold yellow, SUCCESS green, FAILURE bold red, INVALID dim
    for sgr, name in (("1;33", "root"), ("32", "done"), ("1;31", "bad"), ("2", "later")):
        assert f"\x1b[{sgr}m{name}" in out, (name, out)


def test_key_reader_parses_arrows_and_line_commands() -> None:
    assert KeyReader._tty_keys("\x1b[A\x1b[B\x1bOC\x1b[Dq t") == [
        "up",
        "down",
        "right",
        "left",
        "q",
        "stop",
        "t",
    ]
    reader = KeyReader(None)
    assert reader._line_keys("t\nww\n \nd") == ["t", "up", "up", "stop"]
    assert reader._line_keys("\nq\n") == ["right", "q"]


def test_monitor_once_with_no_mission_there_exits_1() -> None:
    """A script asking 'is a mission running?' must be able to tell from the exit."""
    result = _monitor_of_nobody("--once", "--duration", "1")
    assert result.returncode == 1, result.stderr
    assert "waiting for a mission..." in result.stdout and "Traceback" not in result.stderr
