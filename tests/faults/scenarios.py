"""Faults a robot meets, injected into real processes over real Zenoh, and measured.

Each scenario starts ``eva sim`` at real time (``--speed 1``, as a robot runs), an
``eva run`` of a mission against it, injects one fault, and returns what it measured:
the wall time to detect the fault, to stop the robot, what the robot did afterwards
(from the simulator's ground truth, ``sim_truth.json``), and whether any journaled event
was lost. ``tests/faults/test_faults.py`` asserts the targets on these figures;
``benchmarks/faults.py`` records them for ``docs/reliability.md``.
"""

from __future__ import annotations

import json
import math
import os
import resource
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

TESTS = Path(__file__).resolve().parent.parent
ROOT = TESTS.parent
for folder in (str(ROOT), str(TESTS)):
    if folder not in sys.path:
        sys.path.insert(0, folder)

from faults.proxy import FaultProxy  # noqa: E402

from eva_missions.backend import Backend  # noqa: E402
from eva_missions.transport.session import free_loopback_endpoint, open_session  # noqa: E402

VG12 = ROOT / "worlds" / "vg12" / "world.yaml"
FAR_GOAL = "goal=[4.8, -1.0, 0]"  # across the room: about 25 s of driving
ROUTE = "route=[[1.0, -2.3], [2.75, -0.8], [0.0, 0.0]]"
POLL_S = 0.01
STILL = 1e-3  # m/s and rad/s: the robot stands still


# -- processes ------------------------------------------------------------------------------
class Sim:
    def __init__(self, tmp: Path, speed: str = "1") -> None:
        self.endpoint = free_loopback_endpoint()
        self.port = int(self.endpoint.rsplit(":", 1)[1])
        self.truth = tmp / "sim_truth.json"
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "sim_backend",
                "--world",
                str(VG12),
                "--listen",
                self.endpoint,
                "--speed",
                speed,
                "--truth",
                str(self.truth),
            ],
            cwd=ROOT,
            stderr=subprocess.PIPE,
            text=True,
        )

    def stop(self) -> dict[str, Any]:
        """Stop (SIGTERM: it writes its truth) and return the truth record."""
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGCONT)  # a stopped process cannot exit
            self.process.terminate()
            try:
                self.process.wait(15)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stderr:
            self.process.stderr.close()
        return json.loads(self.truth.read_text()) if self.truth.exists() else {}


class Run:
    def __init__(
        self,
        report: Path,
        connect: str,
        *extra: str,
        mission: str = "missions/goto.yaml",
        preexec: Callable[[], None] | None = None,
    ) -> None:
        self.report = report
        self.journal = report / "events.jsonl"
        self.process = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "eva_missions.cli",
                "run",
                mission,
                "--connect",
                connect,
                "--report",
                str(report),
                "--control",
                free_loopback_endpoint(),
                *extra,
            ],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            preexec_fn=preexec,
        )

    def events(self) -> list[dict[str, Any]]:
        if not self.journal.exists():
            return []
        return [json.loads(line) for line in self.journal.read_text().splitlines() if line]

    def has(self, event_type: str) -> bool:
        return any(e["type"] == event_type for e in self.events())

    def finish(self, timeout: float = 60) -> tuple[int, str]:
        """Exit status and everything printed (the result line goes to stdout)."""
        stdout, stderr = self.process.communicate(timeout=timeout)
        return self.process.returncode, stderr + stdout

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        if self.process.stderr:
            self.process.stderr.close()


@contextmanager
def watcher(sim: Sim) -> Iterator[Backend]:
    """A client on the simulator's own endpoint that owns nothing and only looks."""
    with open_session(connect=[sim.endpoint]) as session:
        backend = Backend(session)
        backend.connect(30.0)
        try:
            yield backend
        finally:
            backend.close()


def moving(backend: Backend) -> bool:
    velocity = backend.call("state")["velocity"]
    return abs(velocity["linear"]) > STILL or abs(velocity["angular"]) > STILL


def wait_for(predicate: Callable[[], bool], timeout: float) -> float | None:
    """Wall seconds until ``predicate`` holds, or None."""
    start = time.monotonic()
    while time.monotonic() - start < timeout:
        if predicate():
            return time.monotonic() - start
        time.sleep(POLL_S)
    return None


def driving(run: Run, look: Backend, timeout: float = 60) -> None:
    if wait_for(lambda: run.has("skill_start") and moving(look), timeout) is None:
        raise AssertionError("the mission never got the robot moving")
    time.sleep(1.0)  # well under way


def lost_events(journal_before: list[dict[str, Any]], report: Path) -> int:
    """Events journaled before the fault that are not in the journal after it."""
    after_path = report / "events.jsonl"
    after = [json.loads(line) for line in after_path.read_text().splitlines() if line]
    keys = {json.dumps(e, sort_keys=True) for e in after}
    return sum(json.dumps(e, sort_keys=True) not in keys for e in journal_before)


def moved_between(truth: dict[str, Any], t_from: float, t_to: float = math.inf) -> float:
    """Metres the true robot drove between backend times ``t_from`` and ``t_to``."""
    points = [p for p in truth.get("trajectory", []) if t_from <= p[0] <= t_to]
    return sum(math.dist(a[1:3], b[1:3]) for a, b in zip(points, points[1:], strict=False))


# -- scenarios ------------------------------------------------------------------------------
def executive_killed(tmp: Path) -> dict[str, Any]:
    """SIGKILL ``eva run`` mid-drive: the backend's dead-man stops the robot; then
    ``eva run --resume`` finishes the mission."""
    sim = Sim(tmp)
    try:
        run = Run(tmp / "report", sim.endpoint, "--param", FAR_GOAL)
        with watcher(sim) as look:
            driving(run, look)
            before = run.events()
            run.kill()
            stop_s = wait_for(lambda: not moving(look), 5.0)
            killed_t = look.call("state")["t"]
            time.sleep(1.0)  # stopped, and it stays stopped until an executive comes back
            still_t = look.call("state")["t"]
            resumed = Run(tmp / "report", sim.endpoint, "--resume", str(tmp / "report"))
            code, stderr = resumed.finish(120)
        truth = sim.stop()
        report = json.loads((tmp / "report" / "report.json").read_text())
        return {
            "stop_s": stop_s,
            "resume_exit": code,
            "resume_status": report["status"],
            "final_error_m": math.dist(truth["final_pose"][:2], (4.8, -1.0)),
            "moved_while_orphaned_m": moved_between(truth, killed_t, still_t),
            "lost_events": lost_events(before, tmp / "report"),
            "stderr": stderr[-300:],
        }
    finally:
        sim.stop()


def backend_hung(tmp: Path) -> dict[str, Any]:
    """SIGSTOP the simulator mid-drive: the executive ends ``backend_lost``; on SIGCONT no
    stale goal moves the robot."""
    sim = Sim(tmp)
    try:
        run = Run(tmp / "report", sim.endpoint, "--param", FAR_GOAL)
        with watcher(sim) as look:
            driving(run, look)
            before = run.events()
            frozen_t = look.call("state")["t"]
        os.kill(sim.process.pid, signal.SIGSTOP)
        detect_s = wait_for(lambda: run.has("backend_lost"), 10.0)
        code, _ = run.finish(60)
        time.sleep(max(0.0, 2.5 - (detect_s or 0.0)))  # asleep longer than the lease
        os.kill(sim.process.pid, signal.SIGCONT)
        time.sleep(2.0)  # awake: would a stale goal drive on?
        truth = sim.stop()
        return {
            "detect_s": detect_s,
            "exit": code,
            "moved_after_wake_m": moved_between(truth, frozen_t + 0.3),
            "lost_events": lost_events(before, tmp / "report"),
        }
    finally:
        sim.stop()


def link_fault(tmp: Path, fault: str, reconnect_s: float = 0.0) -> dict[str, Any]:
    """A ``stall`` or ``cut`` of the link between executive and backend (a TCP proxy);
    with ``reconnect_s`` the link comes back after 2 s and the mission goes on."""
    sim = Sim(tmp)
    proxy = FaultProxy(sim.port)
    try:
        run = Run(
            tmp / "report", proxy.endpoint, "--param", FAR_GOAL, "--reconnect-s", str(reconnect_s)
        )
        with watcher(sim) as look:
            driving(run, look)
            before = run.events()
            getattr(proxy, fault)()
            detect_s = wait_for(lambda: run.has("backend_lost") or run.has("link_lost"), 10.0)
            stop_s = wait_for(lambda: not moving(look), 5.0)
            if reconnect_s > 0:
                time.sleep(max(0.0, 2.0 - (stop_s or 0.0)))
                proxy.resume() if fault == "stall" else proxy.restore()
            code, stderr = run.finish(120)
        truth = sim.stop()
        report = json.loads((tmp / "report" / "report.json").read_text())
        types = [e["type"] for e in report["events"]]
        return {
            "detect_s": detect_s,
            "stop_s": stop_s,
            "exit": code,
            "status": report["status"],
            "reason": report.get("reason"),
            "restored": "link_restored" in types,
            "resent": "goal_resent" in types,
            "final_error_m": math.dist(truth["final_pose"][:2], (4.8, -1.0)),
            "lost_events": lost_events(before, tmp / "report"),
            "stderr": stderr[-300:],
        }
    finally:
        proxy.close()
        sim.stop()


def link_delayed(tmp: Path, delay_s: float = 0.05) -> dict[str, Any]:
    """Every chunk held ``delay_s`` each way: the mission still succeeds, no false loss."""
    sim = Sim(tmp, speed="2")
    proxy = FaultProxy(sim.port)
    proxy.delay(delay_s)
    try:
        run = Run(tmp / "report", proxy.endpoint, "--param", "goal=[1.0, -2.3, 0]")
        code, _ = run.finish(120)
        report = json.loads((tmp / "report" / "report.json").read_text())
        return {
            "exit": code,
            "status": report["status"],
            "false_losses": sum(e["type"] == "backend_lost" for e in report["events"]),
        }
    finally:
        proxy.close()
        sim.stop()


def report_folder_unwritable(tmp: Path) -> dict[str, Any]:
    """A report folder under a plain file: bad input before anything moves."""
    blocker = tmp / "a-file"
    blocker.write_text("not a folder")
    sim = Sim(tmp)
    try:
        with watcher(sim) as look:
            start = look.call("state")["pose"]
            run = Run(blocker / "report", sim.endpoint, "--param", FAR_GOAL)
            code, stderr = run.finish(60)
            time.sleep(0.5)
            end = look.call("state")["pose"]
        return {
            "exit": code,
            "stderr": stderr.strip(),
            "moved_m": math.dist((start["x"], start["y"]), (end["x"], end["y"])),
        }
    finally:
        sim.stop()


def journal_write_fails(tmp: Path, limit_bytes: int = 900) -> dict[str, Any]:
    """Files of ``eva run`` capped (RLIMIT_FSIZE): the journal write fails mid-drive;
    the mission ends ``journal_write_failed``, the robot stops, whole lines are kept."""

    def cap() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))

    sim = Sim(tmp)
    try:
        with watcher(sim) as look:
            run = Run(
                tmp / "report",
                sim.endpoint,
                "--param",
                ROUTE,
                preexec=cap,
                mission="missions/route.yaml",
            )
            moved = wait_for(lambda: moving(look), 60)
            code, stderr = run.finish(120)
            stop_s = wait_for(lambda: not moving(look), 5.0)
        text = (tmp / "report" / "events.jsonl").read_text()
        lines = text.splitlines()
        whole = all(_is_json(line) for line in lines) and (not text or text.endswith("\n"))
        return {
            "exit": code,
            "stderr": stderr.strip(),
            "stop_s": stop_s,
            "moved": moved,
            "reason_shown": "journal_write_failed" in stderr,
            "journal_lines": len(lines),
            "journal_whole": whole,
            "journal_bytes": len(text.encode()),
        }
    finally:
        sim.stop()


def _is_json(line: str) -> bool:
    try:
        json.loads(line)
    except ValueError:
        return False
    return True


SCENARIOS: dict[str, Callable[[Path], dict[str, Any]]] = {
    "executive_killed": executive_killed,
    "backend_hung": backend_hung,
    "link_stalled": lambda tmp: link_fault(tmp, "stall"),
    "link_cut": lambda tmp: link_fault(tmp, "cut"),
    "link_cut_and_restored": lambda tmp: link_fault(tmp, "cut", reconnect_s=8.0),
    "link_delayed": link_delayed,
    "report_folder_unwritable": report_folder_unwritable,
    "journal_write_fails": journal_write_fails,
}


def run_all() -> dict[str, dict[str, Any]]:
    out = {}
    for name, scenario in SCENARIOS.items():
        with tempfile.TemporaryDirectory() as tmp:
            out[name] = scenario(Path(tmp))
    return out
