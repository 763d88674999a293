"""Executive overhead per tick beyond the tree's own tick (target: at most 0.2 ms).

A compiled mission of ``--leaves`` leaves under a ``parallel`` (so every tick visits every
node). ``--changing`` of them are ``repeat: wait 0.1 s`` branches whose leaf goes
RUNNING -> SUCCESS -> RUNNING, so that many statuses change on *every* tick; the others
stay RUNNING. The executive runs with what it has in ``eva run``: a real zenoh session with
its :class:`ControlServer` (the tree is published at each change, status each second) and
a second session subscribed to the tree (a monitor) and to the journal events (as a
console is: every event is then published on ``mission/event``, one a message; with
nobody subscribed they cost nothing), and a journal file on disk (every status change
is an event written and flushed). The backend is an in-memory clock:
its round trips are the transport benchmark's, not the executive's.

Two copies of the mission are ticked in interleaved blocks: one by ``tree.tick()`` alone,
one by ``Executive.tick()``; the overhead is the difference of the medians of their
process CPU time per tick (all threads, so zenoh's own work counts, the monitor's
receiving too; robust to other processes' load), with the wall-time difference beside
it. Each copy has its own clock, so the bare tree sees the same status changes.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from eva_missions.context import MissionContext  # noqa: E402
from eva_missions.control import ControlServer  # noqa: E402
from eva_missions.executive import Executive  # noqa: E402
from eva_missions.language.budgets import MAX_JOURNAL_BYTES  # noqa: E402
from eva_missions.language.compiler import compile_mission  # noqa: E402
from eva_missions.protocol import Keys  # noqa: E402
from eva_missions.transport.session import free_loopback_endpoint, open_session  # noqa: E402

METHOD = "medians of CPU time over interleaved blocks of ticks, one run per case"
TARGET_MS = 0.2
TICK_S = 0.1
BLOCK = 20  # ticks per block; blocks alternate between the bare tree and the executive
CASES = (0, 10, 100, 1000)  # leaves whose status changes every tick
EVENT_BYTES = 120  # about one status event in the journal


def ticks_within_budget(ticks: int, changing: int) -> int:
    """At most ``ticks``, fewer where the events would pass 70 % of the run's journal
    budget (a mission that changes 1000 statuses a tick fills it in about a minute)."""
    fit = int(0.7 * MAX_JOURNAL_BYTES / (max(changing, 1) * EVENT_BYTES))
    return max(BLOCK, min(ticks, fit // BLOCK * BLOCK))


class Backend:
    """The in-memory backend: a clock (``time``, ``advance``) and a snapshot, no robot."""

    pose = (0.0, 0.0, 0.0)
    goals_sent = 0  # no goals: the tree's leaves do not move a robot

    def __init__(self) -> None:
        self.time = 0.0
        self.snapshot: dict[str, Any] = {"battery": 1.0, "t": 0.0, "teleop": False}

    def advance(self, dt: float) -> None:
        self.time = round(self.time + dt, 9)
        self.snapshot["t"] = self.time


def mission_text(leaves: int, changing: int) -> str:
    """``changing`` branches that change status every tick, the rest RUNNING leaves."""
    lines = ["mission: overhead", "root:", "  parallel:", "    policy: all", "    children:"]
    lines += ["      - repeat: {times: -1, do: {wait: {seconds: 0.1}}}"] * changing
    lines += ["      - running: {}"] * (leaves - changing)
    return "\n".join(lines) + "\n"


class Monitor:
    """A second zenoh session subscribed to the executive's tree, as ``eva monitor``, and
    (``events``) to its journal events, as ``eva console`` is."""

    def __init__(self, endpoint: str, robot: str, events: bool = True) -> None:
        self.session = open_session(connect=[endpoint])
        self.received = 0
        self.events = 0
        self._lock = threading.Lock()
        keys = Keys(robot)
        self._subs = [self.session.declare_subscriber(keys.mission("tree"), self._on_tree)]
        if events:
            event = self.session.declare_subscriber(keys.mission("event"), self._on_event)
            self._subs.append(event)

    def _on_tree(self, _sample: Any) -> None:
        with self._lock:  # only counts: callbacks do no work
            self.received += 1

    def _on_event(self, _sample: Any) -> None:
        with self._lock:
            self.events += 1

    def close(self) -> None:
        for sub in self._subs:
            sub.undeclare()
        self.session.close()


def measure(leaves: int, changing: int, ticks: int, tmp: Path) -> dict[str, Any]:
    """One case: medians of the bare and the executive tick, events and trees sent."""
    path = tmp / f"overhead_{changing}.yaml"
    path.write_text(mission_text(leaves, changing))
    bare_tree = compile_mission(path).tree
    bare_backend = Backend()
    bare_tree.setup(context=MissionContext(bare_backend))
    endpoint = free_loopback_endpoint()
    session = open_session(listen=[endpoint])
    monitor = Monitor(endpoint, "bench")
    control = ControlServer(session, "bench")
    backend = Backend()
    context = MissionContext(backend, tmp)
    context.open_journal(tmp / f"events_{changing}.jsonl")
    executive = Executive(compile_mission(path), backend, context, TICK_S, control=control)
    try:
        executive.setup()
        executive.begin()
        time.sleep(0.5)  # let the monitor's subscription reach the executive's session
        bare, full = _Times(), _Times()
        events_before = len(context.events)
        for _ in range(max(1, ticks_within_budget(ticks, changing) // BLOCK)):
            for _ in range(BLOCK):
                bare_backend.advance(TICK_S)
                with bare:
                    bare_tree.tick()
            for _ in range(BLOCK):
                backend.advance(TICK_S)
                with full:
                    executive.tick()
        events = len(context.events) - events_before
        time.sleep(0.3)  # the last publications in flight
    finally:
        context.close_journal()
        control.close()
        monitor.close()
        session.close()
    return {
        "leaves": leaves,
        "changing": changing,
        "ticks": len(full.cpu),
        "tree_tick_ms": bare.median("cpu"),
        "executive_tick_ms": full.median("cpu"),
        "executive_tick_p95_ms": full.p95("cpu"),
        "overhead_ms": round(full.median("cpu") - bare.median("cpu"), 4),
        "wall_tree_tick_ms": bare.median("wall"),
        "wall_executive_tick_ms": full.median("wall"),
        "wall_overhead_ms": round(full.median("wall") - bare.median("wall"), 4),
        "events_per_tick": round(events / len(full.cpu), 1),
        "trees_received": monitor.received,
        "events_received": monitor.events,
    }


class _Times:
    """Process CPU time (all threads: zenoh's included) and wall time of each ``with``."""

    def __init__(self) -> None:
        self.cpu: list[float] = []
        self.wall: list[float] = []

    def __enter__(self) -> None:
        self._cpu, self._wall = time.process_time(), time.perf_counter()

    def __exit__(self, *_: object) -> None:
        self.cpu.append(time.process_time() - self._cpu)
        self.wall.append(time.perf_counter() - self._wall)

    def median(self, kind: str) -> float:
        return round(statistics.median(getattr(self, kind)) * 1e3, 4)

    def p95(self, kind: str) -> float:
        values = sorted(getattr(self, kind))
        return round(values[max(0, int(0.95 * len(values)) - 1)] * 1e3, 4)


def run(smoke: bool = False) -> dict[str, Any]:
    """Every case of ``CASES`` on 1000 leaves (smoke: 50 leaves, 40 ticks)."""
    leaves, ticks = (50, 40) if smoke else (1000, 400)
    with tempfile.TemporaryDirectory() as tmp:
        changing = sorted({min(c, leaves) for c in CASES})
        cases = [measure(leaves, c, ticks, Path(tmp)) for c in changing]
    return {"leaves": leaves, "tick_s": TICK_S, "target_ms": TARGET_MS, "cases": cases}


def tables(figures: dict[str, Any]) -> dict[str, str]:
    lines = [
        "| leaves changing status every tick | events per tick | tree tick, CPU (median) "
        "| executive tick, CPU (median / p95) | overhead, CPU | overhead, wall "
        "| trees received by the monitor |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in figures["cases"]:
        lines.append(
            f"| {c['changing']} of {c['leaves']} | {c['events_per_tick']} | "
            f"{c['tree_tick_ms']:.2f} ms | {c['executive_tick_ms']:.2f} / "
            f"{c['executive_tick_p95_ms']:.2f} ms | {c['overhead_ms']:.3f} ms | "
            f"{c['wall_overhead_ms']:.3f} ms | {c['trees_received']} of {c['ticks']} ticks |"
        )
    return {"overhead": "\n".join(lines)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    rows = []
    for c in figures["cases"]:
        met = "yes" if c["overhead_ms"] <= figures["target_ms"] else "no"
        rows.append(
            (
                f"executive overhead per tick <= {figures['target_ms']} ms (4), "
                f"{c['changing']} of {c['leaves']} leaves changing per tick",
                f"{c['overhead_ms']:.3f} ms",
                met,
            )
        )
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="a tiny case")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    figures = run(args.smoke)
    print(json.dumps(figures, indent=1) if args.json else tables(figures)["overhead"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
