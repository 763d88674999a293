"""``eva teleop`` against the real simulator over zenoh: scripted stdin and a terminal."""

from __future__ import annotations

import fcntl
import math
import os
import select
import signal
import struct
import subprocess
import sys
import termios
from pathlib import Path

from conftest import wait_until

from eva_missions.teleop_cli import Limits, TeleopState

ROOT = Path(__file__).resolve().parent.parent


def _teleop(endpoint: str, stdin: int, *extra: str) -> subprocess.Popen[bytes]:
    """Started before the test opens its own zenoh session (no fork after opening one)."""
    return subprocess.Popen(
        [sys.executable, "-m", "eva_missions.teleop_cli", "--connect", endpoint, *extra],
        cwd=ROOT,
        stdin=stdin,
        stdout=subprocess.PIPE if stdin == subprocess.PIPE else stdin,
        stderr=subprocess.PIPE if stdin == subprocess.PIPE else stdin,
    )


def _moving(backend, linear: float = 0.2, angular: float | None = None) -> bool:
    velocity = backend.advance(0.1)["velocity"]
    turning = angular is None or velocity["angular"] > angular
    return velocity["linear"] > linear and turning


def _still(backend, seconds: float) -> float:
    """Distance travelled over ``seconds`` of sim time."""
    start = backend.pose
    for _ in range(round(seconds / 0.1)):
        backend.advance(0.1)
    return math.dist(start[:2], backend.pose[:2])


def test_scripted_teleop_drives_steadily_and_quit_releases(sim_process, backend_of) -> None:
    # Speed 1: the dead-man's 0.5 s is then 0.5 s of wall time, which a loaded machine's
    # stall of the teleop process must pass before the robot stops (at speed 2 a loaded
    # run saw one stop).
    sim = sim_process(speed="1")
    teleop = _teleop(sim.endpoint, subprocess.PIPE)
    try:
        backend = backend_of(sim)
        teleop.stdin.write(b"t\nw\nw\n")  # take over, two steps: 0.25 m/s (the maximum)
        teleop.stdin.flush()
        assert wait_until(lambda: _moving(backend), 10), backend.snapshot
        assert backend.snapshot["teleop"] is True
        # Steady stream: 2 s (four dead-man periods) at full speed. A stall of the teleop
        # process past the dead-man stops the robot, as it must, for a moment: two
        # samples of twenty may show it; a stream that stopped would show most.
        speeds = [backend.advance(0.1)["velocity"]["linear"] for _ in range(20)]
        assert sum(v <= 0.2 for v in speeds) <= 2 and max(speeds) <= 0.25 + 1e-6, speeds
        assert backend.pose[0] > 0.3
        teleop.stdin.write(b"q\n")
        teleop.stdin.flush()
        out, err = teleop.communicate(timeout=5)
        assert teleop.returncode == 0, err
        assert b"TELEOP" in out and b"v=+0.250 m/s" in out
        snapshot = backend.advance(0.3)  # zero command and release, well within the dead-man
        assert snapshot["velocity"] == {"linear": 0.0, "angular": 0.0}
        assert snapshot["teleop"] is False
        assert _still(backend, 1.0) < 0.005
    finally:
        if teleop.poll() is None:
            teleop.kill()
            teleop.wait()


def test_terminal_arrows_drive_and_the_dead_man_stops_a_killed_teleop(
    sim_process, backend_of
) -> None:
    sim = sim_process(speed="2")
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 10, 160, 0, 0))
    teleop = _teleop(sim.endpoint, slave)

    def drain() -> None:  # keep the terminal's buffer from filling up
        while select.select([master], [], [], 0)[0]:
            os.read(master, 65536)

    try:
        backend = backend_of(sim)
        os.write(master, b"t\x1b[A\x1b[D")  # take over, up (0.125 m/s), left (0.5 rad/s)
        assert wait_until(lambda: drain() or _moving(backend, 0.1, 0.4), 10), backend.snapshot
        velocity = backend.snapshot["velocity"]
        assert abs(velocity["linear"] - 0.125) < 0.01 and abs(velocity["angular"] - 0.5) < 0.01
        teleop.send_signal(signal.SIGKILL)  # the terminal goes away without a word
        teleop.wait(5)
        snapshot = backend.advance(0.7)  # the 0.5 s dead-man, plus a step
        assert snapshot["teleop"] is True  # nobody released: the dead-man stopped it
        assert snapshot["velocity"] == {"linear": 0.0, "angular": 0.0}
        assert _still(backend, 1.0) < 0.005
    finally:
        if teleop.poll() is None:
            teleop.kill()
            teleop.wait()
        os.close(master)
        os.close(slave)


def test_keys_step_clamp_and_stop() -> None:
    state = TeleopState(Limits())
    for key in ("up", "up", "up", "left", "left", "left"):
        assert state.press(key)
    assert (state.linear, state.angular) == (0.25, 1.0)
    for key in ("down",) * 5 + ("right",) * 5:
        state.press(key)
    assert (state.linear, state.angular) == (-0.25, -1.0)
    state.press("stop")
    assert (state.linear, state.angular) == (0.0, 0.0)
    state.press("up")
    state.press("t")  # taking over starts from a standstill
    assert state.active and state.linear == 0.0
    assert state.press("q") is False


def test_a_scripted_teleop_with_nobody_there_gives_up_with_a_line() -> None:
    """Without a terminal nobody can press Ctrl-C: it must not wait for ever."""
    from eva_missions.teleop_cli import SCRIPTED_WAIT_S
    from eva_missions.transport.session import free_loopback_endpoint

    endpoint = free_loopback_endpoint()
    teleop = _teleop(endpoint, subprocess.PIPE)
    try:
        out, err = teleop.communicate(b"", timeout=SCRIPTED_WAIT_S + 20)
    finally:
        if teleop.poll() is None:
            teleop.kill()
            teleop.wait()
    assert teleop.returncode == 1, err
    assert f"nothing answers at {endpoint}".encode() in err and b"Traceback" not in err


def test_a_teleop_of_a_robot_nobody_serves_fails_with_a_line(sim_process) -> None:
    # The endpoint answers (a simulator of robot eva), but no backend of robot ghost: it
    # said "no backend" on its status line and exited 0, as if it had driven.
    sim = sim_process()
    teleop = _teleop(sim.endpoint, subprocess.PIPE, "--robot", "ghost")
    try:
        out, err = teleop.communicate(b"t\nw\n", timeout=30)
    finally:
        if teleop.poll() is None:
            teleop.kill()
            teleop.wait()
    assert teleop.returncode == 1, err
    line = err.decode().strip().splitlines()[-1]
    assert line.startswith("eva teleop: no backend of robot 'ghost' answered at "), err
    assert "nothing was driven" in line and b"Traceback" not in err
