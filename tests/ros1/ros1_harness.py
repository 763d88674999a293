"""Real ROS 1 processes for tests: a rosmaster on a free port, ``eva ros1-sim`` and
``eva ros1-bridge``, each stopped by its PID.

:class:`Ros1Backend` is what the ``ros1_backend`` fixture yields (the conformance suite
parametrises over it): it starts on construction; ``.endpoint`` is the bridge's zenoh
endpoint, ``.robot`` its robot name, ``.truth_path`` the simulator's ``sim_truth.json``,
``.stop()`` ends everything and ``.kill()`` SIGKILLs the bridge (the backend process).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
OBSTACLES = ROOT / "worlds" / "vg12_obstacles" / "world.yaml"
START_TIMEOUT_S = 30.0
VG12 = ROOT / "worlds" / "vg12" / "world.yaml"
# 5x real time for the missions: one of minutes runs in tens of seconds, while the two
# cores keep up (simulator ~25 % and bridge ~20 % of a core at this factor). The
# conformance suite's default is the simulator driver's: twice real time.
SPEED = 5.0
DEFAULT_SPEED = 2.0


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def ros_env(port: int, ros_home: Path) -> dict[str, str]:
    env = dict(os.environ)
    env.update(
        ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_IP="127.0.0.1", ROS_HOME=str(ros_home)
    )
    env.pop("ROS_HOSTNAME", None)
    return env


def wait_for_text(path: Path, text: str, timeout: float, process: subprocess.Popen) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return True
        if process.poll() is not None:
            return False
        time.sleep(0.05)
    return False


def stop_process(process: subprocess.Popen | None, timeout: float = 10.0) -> int | None:
    """SIGTERM this one process, then SIGKILL it if it does not end in ``timeout``."""
    if process is None:
        return None
    if process.poll() is None:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(5)
    return process.returncode


class Ros1Backend:
    """rosmaster + ``eva ros1-sim`` + ``eva ros1-bridge`` in ``workdir``."""

    robot = "eva"

    def __init__(
        self,
        workdir: Path,
        world: Path = VG12,
        speed: float = DEFAULT_SPEED,
        bridge_args: tuple[str, ...] = (),
        start: bool = True,
    ) -> None:
        self.workdir = workdir
        workdir.mkdir(parents=True, exist_ok=True)
        self.port = free_port()
        self.env = ros_env(self.port, workdir / "ros_home")
        self.truth_path = workdir / "sim_truth.json"
        self.speed = speed
        self.world = world
        self.bridge_args = bridge_args
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.master: subprocess.Popen | None = None
        self.sim: subprocess.Popen | None = None
        self.bridge: subprocess.Popen | None = None
        self._logs: list[Any] = []
        if start:
            self.start()

    def _spawn(self, name: str, argv: list[str]) -> subprocess.Popen:
        log = (self.workdir / f"{name}.log").open("w")
        self._logs.append(log)
        return subprocess.Popen(argv, cwd=ROOT, env=self.env, stdout=log, stderr=subprocess.STDOUT)

    def log(self, name: str) -> str:
        path = self.workdir / f"{name}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def start_master(self) -> None:
        from eva_ros1.master import master_reachable

        self.master = self._spawn("rosmaster", ["rosmaster", "--core", "-p", str(self.port)])
        deadline = time.monotonic() + START_TIMEOUT_S
        while not master_reachable(self.env["ROS_MASTER_URI"]):
            if time.monotonic() > deadline or self.master.poll() is not None:
                raise RuntimeError(f"rosmaster did not start: {self.log('rosmaster')}")
            time.sleep(0.1)

    def start_sim(self) -> None:
        self.sim = self._spawn(
            "ros1-sim",
            [
                sys.executable,
                "-m",
                "eva_missions.cli",
                "ros1-sim",
                "--world",
                str(self.world),
                "--speed",
                str(self.speed),
                "--truth",
                str(self.truth_path),
            ],
        )
        if not wait_for_text(
            self.workdir / "ros1-sim.log", "real time on", START_TIMEOUT_S, self.sim
        ):
            raise RuntimeError(f"eva ros1-sim did not start: {self.log('ros1-sim')}")

    def start_bridge(self) -> None:
        self.bridge = self._spawn(
            "ros1-bridge",
            [
                sys.executable,
                "-m",
                "eva_missions.cli",
                "ros1-bridge",
                "--listen",
                self.endpoint,
                "--speed",
                str(self.speed),
                *self.bridge_args,
            ],
        )
        if not wait_for_text(
            self.workdir / "ros1-bridge.log", "serving robot", START_TIMEOUT_S, self.bridge
        ):
            raise RuntimeError(f"eva ros1-bridge did not start: {self.log('ros1-bridge')}")

    def start(self) -> Ros1Backend:
        """Start the three processes (once; a second call does nothing)."""
        if self.master is not None:
            return self
        try:
            self.start_master()
            self.start_sim()
            self.start_bridge()
        except BaseException:
            self.stop()
            raise
        return self

    def kill_master(self) -> float:
        """SIGKILL the ROS master; return the monotonic time it happened."""
        assert self.master is not None
        self.master.kill()
        killed = time.monotonic()
        self.master.wait(5)
        return killed

    def kill(self) -> None:
        """SIGKILL the bridge, the process that serves Eva (the others are stopped later)."""
        assert self.bridge is not None
        self.bridge.kill()
        self.bridge.wait(10)

    def truth(self) -> dict[str, Any]:
        return json.loads(self.truth_path.read_text())

    def stop(self) -> None:
        for process in (self.bridge, self.sim, self.master):
            stop_process(process)
        for log in self._logs:
            log.close()
        self._logs.clear()


def _run_args(args: tuple[str, ...], ride_out_stalls: bool) -> tuple[str, ...]:
    """``eva run`` on a private control endpoint, riding out a loaded machine's link
    stalls (conftest's STALL_GRACE) unless the test is about losing the backend."""
    from conftest import STALL_GRACE  # tests/ is on the path of the tests that call this

    if args and args[0] == "run":
        if "--control" not in args:
            args = (*args, "--control", f"tcp/127.0.0.1:{free_port()}")
        if ride_out_stalls and "--reconnect-s" not in args:
            args = (*args, *STALL_GRACE)
    return args


def eva_command(
    *args: str, env: dict[str, str] | None = None, timeout: float = 180
) -> subprocess.CompletedProcess[str]:
    """``eva ...`` in a child process (see :func:`_run_args`)."""
    args = _run_args(args, ride_out_stalls=True)
    return subprocess.run(
        [sys.executable, "-m", "eva_missions.cli", *args],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def eva_popen(*args: str, stderr_path: Path, ride_out_stalls: bool = True) -> subprocess.Popen:
    args = _run_args(args, ride_out_stalls)
    with stderr_path.open("w") as stderr:
        return subprocess.Popen(
            [sys.executable, "-m", "eva_missions.cli", *args],
            cwd=ROOT,
            stderr=stderr,
            stdout=subprocess.DEVNULL,
        )
