"""The embedded simulator: ``eva run`` and ``eva watch`` without ``--connect`` start the
simulator as a child process on a private loopback endpoint.

``eva run`` starts it before anything else of the executive loads (``early_simulator``),
so that the child's start-up (interpreter, numpy and OpenCV, the world, the particle
filter's tables) runs on the other core while the executive imports its skills and
compiles the mission. A run that then finds bad input kills the child before it writes
anything (``discard``).
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from eva_missions.transport.session import free_loopback_endpoint

SIM_STOP_TIMEOUT_S = 10.0


class EmbeddedSimulator:
    """The simulator as a child process on a private loopback endpoint.

    Started in its own process group so a Ctrl-C at the terminal reaches only the
    executive, which then cancels the action and stops the child itself.
    """

    def __init__(
        self,
        world: str | None,
        robot: str,
        speed: float | None,
        seed: int,
        truth: Path,
        robots: Sequence[str] | None = None,
    ) -> None:
        """``robots``: several robots of a fleet world in this one simulator (each its
        own backend ``eva/<name>``; ``robot`` is then ignored); see spawn_embedded_sim."""
        self.endpoint = free_loopback_endpoint()
        who = ["--robots", ",".join(robots)] if robots else ["--robot", robot]
        command = [
            sys.executable,
            "-m",
            "sim_backend",
            "--listen",
            self.endpoint,
            *who,
            "--speed",
            "max" if speed is None else str(speed),
            "--seed",
            str(seed),
            "--truth",
            str(truth),
            "--exit-with-parent",
        ]
        if world is not None:
            command += ["--world", world]
        self.process = subprocess.Popen(
            command, stderr=subprocess.PIPE, text=True, start_new_session=True
        )
        self._failure: str | None = None

    @classmethod
    def for_command(cls, args: argparse.Namespace, report_dir: Path) -> EmbeddedSimulator:
        """The simulator that ``eva run`` or ``eva watch``'s --world, --robot, --speed and
        --seed ask for; its ``sim_truth.json`` goes to ``report_dir``."""
        truth = report_dir / "sim_truth.json"
        return cls(args.world, args.robot, args.speed, args.seed, truth)

    def exited(self) -> bool:
        """Whether the child process has ended (it will not serve any more)."""
        return self.process.poll() is not None

    def failure(self) -> str | None:
        """The child's own error line when it has exited already (read once, kept)."""
        if self.process.poll() is None:
            return None
        if self._failure is None:
            text = self.process.stderr.read() if self.process.stderr else ""
            lines = text.strip().splitlines()
            self._failure = (
                lines[-1] if lines else f"simulator exited with status {self.process.returncode}"
            )
        return self._failure

    def begin_stop(self) -> None:
        """Ask the child to stop (it writes its truth and exits) without waiting: the
        executive writes its report meanwhile, and ``stop()`` then waits."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)

    def discard(self) -> None:
        """Kill the child, which then writes nothing: for a run that never started (bad
        input found while the simulator was starting)."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()

    def stop(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(SIM_STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()
        if self.process.stderr:
            self.process.stderr.close()


def spawn_embedded_sim(
    world: str, robots: Sequence[str], speed: float, seed: int, truth: Path
) -> EmbeddedSimulator:
    """One embedded simulator for the robots ``robots`` of the fleet world ``world``
    (``robots:``), free-running at ``speed``: each robot is its own backend under
    ``eva/<name>`` on the returned simulator's ``endpoint``; ``truth`` gets the fleet's
    ``sim_truth.json`` when it stops (``stop()``). Lockstep needs one robot: the child
    refuses several without a speed. Its errors (a robot the world lacks, ...) come back
    as ``failure()`` once it has exited, as for one robot."""
    return EmbeddedSimulator(world, robots[0], speed, seed, truth, robots=list(robots))


@contextmanager
def early_simulator(args: argparse.Namespace) -> Iterator[EmbeddedSimulator | None]:
    """``eva run``'s embedded simulator (None with ``--connect``), started now; the
    ``with`` block passes it on. Whatever the block did not stop (it ended before the
    run began: bad input, an interrupt) is killed on the way out, without a truth file.
    """
    sim = None
    if args.connect is None:
        sim = EmbeddedSimulator.for_command(args, Path(args.resume or args.report))
    try:
        yield sim
    finally:
        if sim is not None:
            sim.discard()
