"""Where a lockstep tick of ``eva run`` goes, timed in both of its real processes.

The mission loop is lockstep: each 0.1 s tick is one ``srv/step`` request from the
executive and its answer from the simulator. This script serves the simulator itself
(``--serve``: the real ``BackendServer`` and ``SimDriver`` on a free loopback endpoint)
and runs ``eva run MISSION --connect`` through ``--executive`` (the real command line),
each with timers wrapped around methods from outside: nothing in the product changes.

Per ``srv/step`` (means and medians over the mission), on the critical path:

- *simulation*: ``SimDriver.advance``, the simulation's step (its costmap update waits
  for ``settle``);
- *server around it*: the rest of the server's ``_advance`` (goals, dead-man, scans and
  publications);
- *answer*: the snapshot, its encoding and zenoh's reply (until zenoh has it);
- *queued*: the request in the server's queue, from zenoh's callback putting it there
  to the server taking it (while the server still updates the costmap, or polls);
- *link and hand-offs*: the executive's wait for the answer less the server's time from
  the request's arrival to the answer (both directions of the link, and zenoh's threads
  and hand-offs at both ends);
- *executive*: from the answer to the next ``srv/step`` request (its tick), less
- *other calls*: the executive's other calls meanwhile (goals sent, and the plans the
  server makes for them).

Off it, while the executive ticks: zenoh's final message of the answer (``query.drop``)
and the costmap update (``settle``). The parts' sum should come to the mission loop's
wall time per tick, from the report. Unlike ``eva run``'s embedded simulator, the
simulator here is up before the executive starts (as a robot is before its mission), so
its warm-up imports are done before the first goal comes.

    python benchmarks/tick_anatomy.py [--mission missions/route.yaml] [--seeds 0 1 2] [--json]
"""

from __future__ import annotations

import argparse
import atexit
import json
import os
import queue
import select
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # run as a plain script from anywhere

VG12 = ROOT / "worlds" / "vg12" / "world.yaml"
ROUTE = "missions/route.yaml"
SMOKE_MISSION = "missions/goto.yaml"
SERVE_TIMEOUT_S = 60.0  # for the server to listen, and for a mission to end
PARTS = ("simulation", "server", "answer", "queued", "link", "executive", "other_calls")
SERVING = "serving"  # what the timed simulator prints once its keys are declared


# -- the simulator's side (a child process) --------------------------------------------
def serve(endpoint: str, seed: int, out: Path) -> int:
    """Serve vg12 in lockstep on ``endpoint`` with timers until SIGTERM; then write one
    record per ``srv/step`` to ``out`` (JSON): milliseconds of each server part."""
    from eva_backend import server as server_mod
    from eva_backend.server import BackendServer
    from eva_missions import protocol
    from eva_missions.transport.session import open_session
    from sim_backend.driver import SimDriver
    from sim_backend.simulator import Simulation
    from sim_backend.world import load_world

    driver = SimDriver(Simulation(load_world(VG12), seed=seed))
    with open_session(listen=[endpoint]) as session:
        server = BackendServer(driver, session, protocol.DEFAULT_ROBOT, None)
        records = _install_server_timers(server, driver, server_mod)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: server.stop())
        start = server.start

        def start_and_tell() -> None:  # the parent starts the executive on this line
            start()
            print(SERVING, flush=True)

        server.start = start_and_tell  # type: ignore[method-assign]
        server.run()
    out.write_text(json.dumps(records))
    return 0


def _install_server_timers(server: Any, driver: Any, server_mod: Any) -> list[dict[str, float]]:
    records: list[dict[str, float]] = []
    now = time.perf_counter
    state: dict[str, Any] = {"current": None, "answered_at": None}

    def add(part: str, seconds: float) -> None:
        if state["current"] is not None:
            state["current"][part] = state["current"].get(part, 0.0) + seconds * 1000.0

    def timed(part: str, call: Callable[..., Any]) -> Callable[..., Any]:
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            start = now()
            try:
                return call(*args, **kwargs)
            finally:
                add(part, now() - start)

        return wrapper

    step, advance, reply = server._step, server._advance, server_mod.reply
    arrivals = server.inbox._queue = _StampingQueue()
    driver.advance = timed("simulation", driver.advance)
    server._advance = timed("advance", advance)  # less the simulation: "server"
    server.snapshot = timed("snapshot", server.snapshot)
    server._settle = timed("settle", server._settle)

    def answering(query: Any, message: Any) -> None:
        if state["current"] is None:
            reply(query, message)
            return
        start, timed_query = now(), _TimedQuery(query)
        reply(timed_query, message)  # the product's reply (it encodes), on a timed query
        add("answer", timed_query.replied - start)
        add("final", timed_query.dropped - timed_query.replied)
        state["answered_at"] = timed_query.replied

    def stepping(query: Any, request: Any) -> None:
        taken = now()
        record: dict[str, float] = {"queued": (taken - arrivals.last_step) * 1000.0}
        state["current"] = record
        try:
            step(query, request)
        finally:
            state["current"] = None
        record["server"] = record.pop("advance", 0.0) - record.get("simulation", 0.0)
        record["answer"] = record.get("answer", 0.0) + record.pop("snapshot", 0.0)
        record["request_to_answer"] = (state["answered_at"] - taken) * 1000.0
        records.append(record)

    server_mod.reply = answering
    server._step = stepping
    return records


class _StampingQueue(queue.SimpleQueue[tuple[str, Any]]):
    """The server's inbox queue, noting when the last ``srv/step`` request came in (as
    zenoh's callback put it in)."""

    last_step = 0.0

    def put(self, item: tuple[str, Any], block: bool = True, timeout: float | None = None) -> None:
        if item[0] == "srv:step":
            self.last_step = time.perf_counter()
        super().put(item, block, timeout)


class _TimedQuery:
    """A zenoh query that notes when its reply was handed to zenoh (``replied``: the
    answer is on its way) and when its final message was (``dropped``)."""

    def __init__(self, query: Any) -> None:
        self._query = query
        self.key_expr = query.key_expr
        self.replied = self.dropped = time.perf_counter()

    def reply(self, *args: Any, **kwargs: Any) -> None:
        self._query.reply(*args, **kwargs)
        self.replied = time.perf_counter()

    def drop(self) -> None:
        self._query.drop()
        self.dropped = time.perf_counter()


# -- the executive's side (a child process) --------------------------------------------
def executive(out: Path, argv: list[str]) -> int:
    """``eva`` with ``argv``, timing each ``srv/step`` call: ``wait`` from the request to
    its answer; since the previous answer, ``other``: the time spent in other calls
    (goals sent, their results), and ``gap``: the rest (ms). Written to ``out`` (JSON)
    at exit."""
    from eva_missions.cli import main
    from eva_missions.transport.rpc import RpcClient

    calls: list[dict[str, float]] = []
    call_raw = RpcClient.call_raw
    last_answer: float | None = None  # when the last srv/step call returned
    other_ms = 0.0  # spent in other calls since then

    def timed_call(self: RpcClient, key: str, *args: Any, **kwargs: Any) -> Any:
        nonlocal last_answer, other_ms
        start = time.perf_counter()
        try:
            return call_raw(self, key, *args, **kwargs)
        finally:
            end = time.perf_counter()
            if not key.endswith("/srv/step"):
                other_ms += (end - start) * 1000.0
            else:
                call = {"wait": (end - start) * 1000.0}
                if last_answer is not None:
                    call["gap"] = (start - last_answer) * 1000.0 - other_ms
                    call["other"] = other_ms
                calls.append(call)
                last_answer, other_ms = end, 0.0

    RpcClient.call_raw = timed_call  # type: ignore[method-assign]
    atexit.register(lambda: out.write_text(json.dumps(calls)))
    return main(argv)


# -- the measurement ----------------------------------------------------------------------
def measure(seed: int, mission: str = ROUTE) -> dict[str, Any]:
    """One run of ``mission`` on vg12 with both sides timed; per-tick figures (ms)."""
    from eva_missions.transport.session import free_loopback_endpoint

    endpoint = free_loopback_endpoint()
    with tempfile.TemporaryDirectory() as tmp:
        server_out, exec_out = Path(tmp) / "server.json", Path(tmp) / "executive.json"
        script = str(Path(__file__).resolve())
        server = subprocess.Popen(
            [sys.executable, script, "--serve", endpoint, str(seed), str(server_out)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        try:
            _wait_serving(server)
            # The control endpoint of a plain run (a router session) on a free port, so
            # that the run cannot meet another executive's.
            control = free_loopback_endpoint()
            command = ["run", mission, "--connect", endpoint, "--report", tmp, "--control", control]
            run = subprocess.run(
                [sys.executable, script, "--executive", str(exec_out), "--", *command],
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=SERVE_TIMEOUT_S,
            )
            if run.returncode != 0:
                raise RuntimeError(f"eva run failed ({run.returncode}): {run.stderr[-500:]}")
        finally:
            server.send_signal(signal.SIGTERM)
            server.wait(SERVE_TIMEOUT_S)
        report = json.loads((Path(tmp) / "report.json").read_text())
        served = json.loads(server_out.read_text())
        calls = json.loads(exec_out.read_text())
    return {"seed": seed, **anatomy(served, calls, report)}


def _wait_serving(process: subprocess.Popen[str]) -> None:
    """Until the timed simulator says it serves (its keys declared)."""
    assert process.stdout is not None
    ready, _, _ = select.select([process.stdout], [], [], SERVE_TIMEOUT_S)
    if not ready or process.stdout.readline().strip() != SERVING:
        process.kill()
        stderr = process.stderr.read() if process.stderr else ""
        raise RuntimeError(f"the timed simulator did not start serving: {stderr[-500:]}")


def anatomy(
    served: list[dict[str, float]], calls: list[dict[str, float]], report: dict[str, Any]
) -> dict[str, Any]:
    """Per-tick means and medians of each part from the two sides' records."""
    if len(served) != len(calls) or not calls:
        raise RuntimeError(f"{len(served)} steps served but {len(calls)} step calls timed")
    link = [
        c["wait"] - s["request_to_answer"] - s["queued"] for s, c in zip(served, calls, strict=True)
    ]
    columns: dict[str, list[float]] = {
        "queued": [s["queued"] for s in served],
        "simulation": [s.get("simulation", 0.0) for s in served],
        "server": [s["server"] for s in served],
        "answer": [s.get("answer", 0.0) for s in served],
        "link": link,
        "executive": [c["gap"] for c in calls[1:]],
        "other_calls": [c["other"] for c in calls[1:]],
        "final": [s.get("final", 0.0) for s in served],
        "settle": [s.get("settle", 0.0) for s in served],
    }
    ticks = len(calls)
    wall = float(report["wall_time_s"])
    return {
        "ticks": ticks,
        "sim_time_s": float(report["sim_time_s"]),
        "loop_ms_per_tick": round(wall * 1000.0 / ticks, 3),
        "real_time_factor": round(float(report["sim_time_s"]) / wall, 1),
        "mean_ms": {k: round(statistics.fmean(v), 4) for k, v in columns.items()},
        "median_ms": {k: round(statistics.median(v), 4) for k, v in columns.items()},
    }


# -- the benchmark's interface ----------------------------------------------------------
METHOD = "one run per seed; each part a mean (and a median) over the run's srv/step calls"
SEEDS = (0, 1, 2)


def run(smoke: bool = False) -> dict[str, Any]:
    """The route per seed (smoke: the goto mission, seed 0)."""
    if smoke:
        return {"mission": SMOKE_MISSION, "runs": [measure(0, SMOKE_MISSION)]}
    return {"mission": ROUTE, "runs": [measure(seed) for seed in SEEDS]}


LABELS = {
    "simulation": "the simulation's step (`SimDriver.advance`)",
    "server": "the server around it (goals, dead-man, scans, publications)",
    "answer": "the snapshot, its encoding and zenoh's reply",
    "queued": "the request in the server's queue (behind the costmap update, or the poll)",
    "link": "link and hand-offs (the executive's wait less the server's time and queue)",
    "executive": "the executive, from the answer to its next request (its tick)",
    "other_calls": "the executive's other calls meanwhile (goals sent and their plans)",
}


def parts_ms(run: dict[str, Any]) -> float:
    """The sum of a run's parts per tick (means, ms): its tick, accounted for."""
    return float(sum(run["mean_ms"][p] for p in PARTS))


def tables(figures: dict[str, Any]) -> dict[str, str]:
    runs = figures["runs"]
    header = " | ".join(f"seed {r['seed']}" for r in runs)
    lines = [f"| per 0.1 s tick, ms (mean; median) | {header} |", "|---" * (len(runs) + 1) + "|"]

    def row(label: str, cell: Callable[[dict[str, Any]], str]) -> None:
        lines.append(f"| {label} | " + " | ".join(cell(r) for r in runs) + " |")

    def mean_and_median(part: str) -> Callable[[dict[str, Any]], str]:
        return lambda r: f"{r['mean_ms'][part]:.3f}; {r['median_ms'][part]:.3f}"

    for part in PARTS:
        row(LABELS[part], mean_and_median(part))
    row("**sum of the parts**", lambda r: f"**{parts_ms(r):.3f}**")
    row(
        "the mission loop (the report's wall time per tick)",
        lambda r: f"{r['loop_ms_per_tick']:.3f}",
    )
    row("real-time factor of this loop", lambda r: f"{r['real_time_factor']}")
    row("overlapped: zenoh's final message of the answer", mean_and_median("final"))
    row("overlapped: the costmap update after the answer", mean_and_median("settle"))
    row(
        "share of the tick outside the simulation's step",
        lambda r: f"{1 - r['mean_ms']['simulation'] / parts_ms(r):.0%}",
    )
    return {"ticks": "\n".join(lines)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    runs = figures["runs"]
    sim = [r["mean_ms"]["simulation"] for r in runs]
    rest = [parts_ms(r) - r["mean_ms"]["simulation"] for r in runs]
    return [
        (
            "`eva run`'s lockstep tick: the simulation's step, and the rest (14)",
            f"{min(sim):.2f}-{max(sim):.2f} ms + {min(rest):.2f}-{max(rest):.2f} ms "
            "(100x: 1 ms in all)",
            "-",
        )
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mission", default=ROUTE)
    parser.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    figures = {"mission": args.mission, "runs": [measure(s, args.mission) for s in args.seeds]}
    print(json.dumps(figures, indent=1) if args.json else tables(figures)["ticks"])
    return 0


if __name__ == "__main__":
    if len(sys.argv) == 5 and sys.argv[1] == "--serve":
        raise SystemExit(serve(sys.argv[2], int(sys.argv[3]), Path(sys.argv[4])))
    if len(sys.argv) > 3 and sys.argv[1] == "--executive" and sys.argv[3] == "--":
        os.environ.setdefault("PYTHONUNBUFFERED", "1")
        raise SystemExit(executive(Path(sys.argv[2]), sys.argv[4:]))
    raise SystemExit(main())
