"""Shared fixtures: the real simulator process, reached over a real zenoh session."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # benchmarks/ is a folder of scripts, not an installed package
VG12 = ROOT / "worlds" / "vg12" / "world.yaml"


def pytest_sessionstart(session: pytest.Session) -> None:
    """Compile the project's modules to bytecode once, before any test starts a process.

    Where PYTHONDONTWRITEBYTECODE is set (this CI machine sets it) no process writes
    bytecode, so each of the suite's hundreds of ``eva`` and simulator processes would
    compile the same hundred modules from source again: 0.3 to 0.5 s of CPU each.
    compileall writes the caches regardless; they are what any first run leaves behind.
    """
    if hasattr(session.config, "workerinput"):  # an xdist worker: the controller did it
        return
    from benchmarks.harness import compile_project  # the benchmarks' processes need it too

    compile_project()


# A backend shares the machine with other tests: under load its clock may stall, or its
# link lease (1 s) expire for a moment, past the executive's hang limit (seen in loaded
# CI runs as 'backend_lost' after 2 s of an `eva watch`). Runs in tests ride out such a
# stall unless the test is about losing the backend; the product's default stays 0.
STALL_GRACE = ("--reconnect-s", "20")


def eva(
    *args: str, timeout: float = 120, check: bool = False, ride_out_stalls: bool = True
) -> subprocess.CompletedProcess[str]:
    """Run the real ``eva`` command line in a child process.

    ``eva run`` and ``eva watch`` get a private control endpoint, so that runs in
    parallel (other test sessions, a developer's own mission) never share the default
    one, and :data:`STALL_GRACE` unless ``ride_out_stalls`` is False.
    """
    if args and args[0] in ("run", "watch") and "--control" not in args:
        from eva_missions.transport.session import free_loopback_endpoint

        args = (*args, "--control", free_loopback_endpoint())
    if ride_out_stalls and args and args[0] in ("run", "watch") and "--reconnect-s" not in args:
        args = (*args, *STALL_GRACE)
    result = subprocess.run(
        [sys.executable, "-m", "eva_missions.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if check and result.returncode != 0:
        raise AssertionError(f"eva {' '.join(args)} exited {result.returncode}: {result.stderr}")
    return result


def read_json(path: Path) -> dict:
    return json.loads(path.read_text())


def write_world(directory: Path, body: str, map_from: Path | None = VG12.parent) -> Path:
    """A world file in ``directory``; the vg12 map is copied beside it unless told otherwise."""
    directory.mkdir(parents=True, exist_ok=True)
    if map_from is not None:
        for name in ("map.yaml", "map.pgm"):
            (directory / name).write_bytes((map_from / name).read_bytes())
    path = directory / "world.yaml"
    path.write_text(body)
    return path


def write_two_room_map(directory: Path) -> None:
    """A 4 m x 2 m map split by a full wall at x = 2: the right room cannot be reached."""
    directory.mkdir(parents=True, exist_ok=True)
    img = np.full((60, 100), 205, np.uint8)  # 5 m x 3 m at 0.05 m
    img[10:50, 10:90] = 254
    img[10:50, [10, 89]] = 0
    img[[10, 49], 10:90] = 0
    img[10:50, 50:52] = 0
    cv2.imwrite(str(directory / "map.pgm"), img)
    (directory / "map.yaml").write_text(
        "image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )


class SimProcess:
    """``eva sim`` in a child process on a free loopback endpoint."""

    def __init__(self, world: Path, speed: str = "max", extra: tuple[str, ...] = ()) -> None:
        from eva_missions.transport.session import free_loopback_endpoint

        self.endpoint = free_loopback_endpoint()
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "sim_backend",
                "--world",
                str(world),
                "--listen",
                self.endpoint,
                "--speed",
                speed,
                *extra,
            ],
            cwd=ROOT,
            stderr=subprocess.PIPE,
            text=True,
        )

    def wait_listening(self, timeout: float = 60.0) -> None:
        """Until the simulator accepts connections on its endpoint, as robots are up
        before an operator starts a watch over them: a loaded machine can take seconds to
        start several, longer than zenoh's retries to link them give a watch."""
        host, port = self.endpoint.split("/", 1)[1].rsplit(":", 1)

        def listening() -> bool:
            if self.process.poll() is not None:
                raise AssertionError(f"simulator exited: {self.process.stderr.read()[-500:]}")
            with socket.socket() as probe:
                return probe.connect_ex((host, int(port))) == 0

        assert wait_until(listening, timeout), f"simulator not listening on {self.endpoint}"

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stderr:
            self.process.stderr.close()


@pytest.fixture
def sim_process() -> Iterator[type[SimProcess]]:
    started: list[SimProcess] = []

    def start(world: Path = VG12, speed: str = "max", extra: tuple[str, ...] = ()) -> SimProcess:
        proc = SimProcess(world, speed, extra)
        started.append(proc)
        return proc

    yield start  # type: ignore[misc]
    for proc in started:
        proc.stop()


@pytest.fixture
def backend_of():
    """Connect a Backend client to a SimProcess; closed deterministically after the test."""
    from eva_missions.backend import Backend
    from eva_missions.transport.session import open_session

    opened: list = []

    def connect(sim: SimProcess):
        session = open_session(connect=[sim.endpoint])
        backend = Backend(session)
        opened.append((session, backend))
        backend.connect(20.0)
        return backend

    yield connect
    for session, backend in opened:
        backend.close()
        session.close()


def wait_until(predicate, timeout: float, step: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return predicate()


os.environ.setdefault("PYTHONUNBUFFERED", "1")


class EvaRun:
    """``eva run`` (or ``eva watch``) in a child process on a private control endpoint."""

    # speed 2 at most: a free-running simulator far above real time leaves too little wall
    # time between the robot's states for a loaded machine (lockstep: speed "max")
    def __init__(
        self,
        *args: str,
        report: Path,
        speed: str = "2",
        command: str = "run",
        ride_out_stalls: bool = True,
    ) -> None:
        from eva_missions.transport.session import free_loopback_endpoint

        if ride_out_stalls and "--reconnect-s" not in args:
            args = (*args, *STALL_GRACE)  # see STALL_GRACE

        self.control = free_loopback_endpoint()
        self.report = report
        self.journal = report / "events.jsonl"
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "eva_missions.cli",
                command,
                *args,
                "--report",
                str(report),
                "--speed",
                speed,
                "--control",
                self.control,
            ],
            cwd=ROOT,
            stderr=subprocess.PIPE,
            text=True,
        )

    def journal_text(self) -> str:
        return self.journal.read_text() if self.journal.exists() else ""

    def wait_for(self, text: str, timeout: float = 60) -> bool:
        """Until ``text`` (an event type, say) is in the journal."""
        return wait_until(lambda: text in self.journal_text(), timeout)

    def finish(self, timeout: float = 120) -> tuple[int, str]:
        _, stderr = self.process.communicate(timeout=timeout)
        return self.process.returncode, stderr

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        if self.process.stderr:
            self.process.stderr.close()


@pytest.fixture
def eva_run() -> Iterator:
    """Start ``eva run`` children; each is killed at the end of the test if still running."""
    started: list[EvaRun] = []

    def start(
        *args: str,
        report: Path,
        speed: str = "4",
        command: str = "run",
        ride_out_stalls: bool = True,
    ) -> EvaRun:
        run = EvaRun(
            *args, report=report, speed=speed, command=command, ride_out_stalls=ride_out_stalls
        )
        started.append(run)
        return run

    yield start
    for run in started:
        run.stop()
