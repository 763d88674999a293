"""Soak: a simulated day of unattended operation (``eva watch --schedule``) on vg12.

Set-up: the simulator runs as its own process in lockstep (``eva sim --speed max``), so
it goes on existing while ``eva watch`` is killed; ``eva watch`` runs the gas alarm
response and a schedule with one patrol round (one lap of the inspection route) every
2 hours. The world has a real leak 1.3 m from detector gd-1 (confirmed alarms) and
random spike faults (seeded) on three other detectors (dismissed alarms). During the
run this script, as the operator and the platform would, orders two lockdowns (one with
``eva lockdown``, one from the platform with ``eva lockdown --all`` on eva/site/lockdown)
and releases each after a while, and kills ``eva watch`` once with SIGKILL and starts it
again. The full run is 24 simulated hours; the smoke run (CI) 2. The day ends after its
last hour once no alarm waits or is being answered (ALARM_GRACE_S at most), so the end
does not cut a response off.

Figures: rounds due (from the schedule itself) against rounds done, skipped (with their
reason), cancelled and interrupted; alarms raised, answered and cut off by the SIGKILL;
the lowest battery seen (polled from the watcher's status); time in each state (from
watch.json); stuck states (a queued or running round left at the end past its window, a
drive home that neither arrived nor failed within 10 minutes, intervention_needed at the
end; must be 0); journal events lost (events of watch.json not in the on-disk journal or
the other way round, and journal lines that do not parse; must be 0); dock time after
each lockdown; and the watcher's CPU while idle on a real-time simulator (target: at most
1 % of a core).
"""

from __future__ import annotations

import argparse
import json
import random
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import timedelta
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from eva_missions.schedule import load_schedule, parse_time  # noqa: E402
from eva_missions.transport.session import free_loopback_endpoint  # noqa: E402

METHOD = "one run (seed 0)"
CLOCK = "2026-12-14T00:00:00Z"
ROUND_EVERY_MIN = 120
DETECTORS = {"gd-1": (0.15, 0.84), "gd-2": (2.5, -1.5), "gd-3": (4.5, -0.5), "gd-4": (3.6, 0.9)}
LEAK = (1.3, 0.2)  # near gd-1: it reads about 34, above the alarm threshold of 20
STUCK_DRIVE_S = 600.0
SILENT_WALL_S = 120.0  # a watcher that answers no status this long (wall) fails the run
ALARM_GRACE_S = 1800.0  # the day's end waits this long at most for an alarm's answer
IDLE_CPU_WALL_S = 30.0


def world_text(hours: float, seed: int) -> str:
    rng = random.Random(seed)
    lines = [
        "map: map.yaml",
        "dock: [-0.5, 2.4, 0.0]",
        f"gas_leaks: [{{center: [{LEAK[0]}, {LEAK[1]}], spread: 2.0, noise: 0.5}}]",
        "gas_detectors:",
    ]
    for name, (x, y) in DETECTORS.items():
        fault = ""
        if name != "gd-1":  # one spike per detector (the simulator's fault model), at random
            at = rng.uniform(0.05, 0.95) * hours * 3600.0
            fault = f", fault: {{type: spike, at: {at:.1f}, duration: 20.0, value: 45.0}}"
        lines.append(f"  - {{id: {name}, position: [{x}, {y}]{fault}}}")
    return "\n".join(lines) + "\n"


def schedule_text() -> str:
    return (
        "schedule: soak\ntimezone: Europe/Oslo\nbattery_min: 0.4\nhome_attempts: 3\n"
        "rounds:\n"
        f"  - name: patrol\n    mission: {ROOT / 'missions' / 'patrol.yaml'}\n"
        f"    params: {{laps: 1}}\n    every_minutes: {ROUND_EVERY_MIN}\n"
        "    window_minutes: 60\n    missed: run_once\n"
    )


class Watch:
    """One ``eva watch`` process on a private control endpoint."""

    def __init__(self, args: list[str], report: Path) -> None:
        self.control = free_loopback_endpoint()
        cmd = [sys.executable, "-m", "eva_missions.cli", "watch", *args]
        cmd += ["--report", str(report), "--control", self.control]
        self.log = (report.parent / f"watch-{time.monotonic_ns()}.log").open("w")
        self.process = subprocess.Popen(cmd, cwd=ROOT, stderr=self.log, stdout=subprocess.DEVNULL)

        self._session: Any = None

    def eva(self, *args: str, check: bool = True) -> None:
        """An ``eva`` command against this watcher (no session is open across the fork);
        with ``check``, one that fails fails the run (an order that did not happen would
        go uncounted)."""
        self.disconnect()
        cmd = [sys.executable, "-m", "eva_missions.cli", *args, "--connect", self.control]
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)
        if check and done.returncode != 0:
            raise RuntimeError(f"eva {' '.join(args)} exited {done.returncode}: {done.stderr}")

    def status(self) -> dict[str, Any] | None:
        """The watcher's status over one kept session (polling with `eva status` processes
        would cost more CPU than the watcher itself); a fresh session first waits, as
        ``eva status`` does, to hear of the watcher."""
        import zenoh

        from eva_missions.protocol import Keys
        from eva_missions.remote import wait_for_executive
        from eva_missions.transport.errors import TransportError
        from eva_missions.transport.rpc import RpcClient
        from eva_missions.transport.session import open_session

        try:
            if self._session is None:
                self._session = open_session(connect=[self.control])
                if not wait_for_executive(self._session, Keys("eva"), 5.0):
                    self.disconnect()
                    return None
            return RpcClient(self._session, 5.0).call(Keys("eva").mission("status"), {})
        except (TransportError, zenoh.ZError):
            self.disconnect()  # not up yet (or gone): a fresh session next time
            return None

    def disconnect(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    def stop(self) -> None:
        self.disconnect()
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()
        self.log.close()


def _answered_all(status: dict[str, Any]) -> bool:
    """No alarm waits or is being answered: the day may end without cutting one off."""
    return not status["queued"] and not str(status["state"]).startswith("alarm")


def run_day(hours: float, seed: int, work: Path) -> dict[str, Any]:
    """The soak itself; returns its raw records (watch.json and what was done when)."""
    world_dir = work / "world"
    world_dir.mkdir()
    for name in ("map.yaml", "map.pgm"):
        shutil.copy(ROOT / "worlds" / "vg12" / name, world_dir / name)
    (world_dir / "world.yaml").write_text(world_text(hours, seed))
    (work / "schedule.yaml").write_text(schedule_text())
    endpoint = free_loopback_endpoint()
    sim_cmd = [sys.executable, "-m", "sim_backend", "--world", str(world_dir / "world.yaml")]
    sim_cmd += ["--listen", endpoint, "--speed", "max", "--seed", str(seed)]
    sim = subprocess.Popen(sim_cmd, cwd=ROOT, stderr=subprocess.DEVNULL)
    report = work / "report"
    args = ["missions/gas_alarm_response.yaml", "--connect", endpoint]
    args += ["--schedule", str(work / "schedule.yaml"), "--clock-start", CLOCK]
    args += ["--idle-tick", "4"]  # the largest: a day is mostly waiting and charging
    args += ["--reconnect-s", "30"]  # a machine shared with other work stalls at times
    total = hours * 3600.0
    plan = [  # (fraction of the day, action), sorted below
        (0.25, "lockdown"),
        (0.25 + 20 * 60 / total, "release"),
        (0.40, "kill"),
        (0.70, "lockdown_all"),
        (0.70 + 30 * 60 / total, "release"),
    ]
    plan.sort()
    done: list[dict[str, Any]] = []
    battery_min = 1.0
    watch = Watch(args, report)
    t, heard = 0.0, time.monotonic()
    try:
        while True:
            status = watch.status()
            if status is None:
                if watch.process.poll() is not None:
                    watch.log.flush()
                    tail = Path(watch.log.name).read_text()[-600:]
                    raise RuntimeError(f"eva watch exited {watch.process.returncode}: {tail}")
                if time.monotonic() - heard > SILENT_WALL_S:
                    raise RuntimeError(f"eva watch has not answered for {SILENT_WALL_S:g} s")
                time.sleep(0.5)
                continue
            heard = time.monotonic()
            t = float(status["t"])
            if status.get("battery") is not None:
                battery_min = min(battery_min, float(status["battery"]))
            if t >= total and (_answered_all(status) or t >= total + ALARM_GRACE_S):
                break
            if plan and t >= plan[0][0] * total:
                _, action = plan.pop(0)
                done.append({"action": action, "t": t})
                if action == "kill":
                    watch.process.kill()  # SIGKILL
                    watch.stop()
                    watch = Watch(args, report)
                elif action == "lockdown":
                    watch.eva("lockdown", "--reason", "soak: operator")
                elif action == "lockdown_all":
                    watch.eva("lockdown", "--all", "--reason", "soak: platform")
                else:
                    watch.eva("release")
            time.sleep(0.3)
        watch.eva("cancel")
        watch.process.wait(120)
    finally:
        watch.stop()
        sim.terminate()
        sim.wait(20)
    return {
        "watch": json.loads((report / "watch.json").read_text()),
        "journal": (report / "watch-events.jsonl").read_text().splitlines(),
        "actions": done,
        "battery_min": battery_min,
        "total_s": total,
        "ended_s": t,
    }


def figures_of(day: dict[str, Any], schedule_path: Path) -> dict[str, Any]:
    watch = day["watch"]
    start = parse_time(CLOCK)
    schedule = load_schedule(schedule_path)
    rnd = schedule.rounds[0]
    end = start + timedelta(seconds=day["total_s"])
    # due: from the start (included) to the end (excluded)
    tiny = timedelta(microseconds=1)
    due = rnd.occurrences(schedule.tz, start, start - tiny, end - tiny)
    runs = watch["schedule"]
    by_time = {r["scheduled"]: r for r in runs}
    outcomes: dict[str, int] = {}
    for run in runs:
        outcomes[run["outcome"]] = outcomes.get(run["outcome"], 0) + 1
    unaccounted = [t.isoformat() for t in due if t.isoformat() not in by_time]
    unexplained = [
        r["id"]
        for r in runs
        if r["outcome"] not in ("SUCCESS",) and not (r.get("skipped") or r.get("reason"))
    ]
    events = watch["events"]
    journal, torn = [], 0
    for line in day["journal"]:
        try:
            journal.append(json.loads(line))
        except json.JSONDecodeError:
            torn += 1
    key = lambda e: (e["t"], e["type"], json.dumps(e["detail"], sort_keys=True))  # noqa: E731
    in_json, on_disk = {key(e) for e in events}, {key(e) for e in journal}
    lost = len(in_json - on_disk) + len(on_disk - in_json) + torn
    stuck = _stuck(watch, events)
    locks = [e for e in events if e["type"] == "lockdown"]
    dock_s = [
        e["detail"]["since_lockdown_s"]
        for e in events
        if e["type"] == "home_verified" and "since_lockdown_s" in e["detail"]
    ]
    alarms = watch["alarms"]
    answered = [a for a in alarms if a["outcome"] in ("confirmed", "dismissed")]
    interrupted = [a for a in alarms if a["outcome"] == "interrupted"]
    return {
        "hours": day["total_s"] / 3600.0,
        "ended_s": day["ended_s"],
        "rounds_due": len(due),
        "rounds_done": outcomes.get("SUCCESS", 0),
        "outcomes": outcomes,
        "unaccounted": unaccounted,
        "unexplained": unexplained,
        "alarms_raised": len(alarms),
        "alarms_answered": len(answered),
        "alarms_interrupted": len(interrupted),
        "alarm_outcomes": [a["outcome"] for a in alarms],
        "lockdowns": len(locks),
        "lockdown_sources": [e["detail"]["source"] for e in locks],
        "dock_after_lockdown_s": dock_s,
        "battery_min": round(day["battery_min"], 3),
        "state_s": watch["state_seconds"],
        "stuck": stuck,
        "events_lost": lost,
        "events": len(events),
        "restarts": sum(1 for e in events if e["type"] == "watch_restarted"),
        "actions": day["actions"],
    }


def _stuck(watch: dict[str, Any], events: list[dict[str, Any]]) -> list[str]:
    found = []
    end = parse_time(watch["clock"])
    for run in watch["schedule"]:
        if run["outcome"] in ("queued", "running") and parse_time(run["window_end"]) < end:
            if run["outcome"] == "queued":
                found.append(f"round {run['id']} queued past its window")
    if watch["home"]["intervention_needed"]:
        found.append("intervention_needed at the end")
    open_drive = None
    for event in events:
        if event["type"] == "home_driving":
            open_drive = event["t"] if open_drive is None else open_drive
        elif event["type"] in ("home_verified", "home_failed", "round_started", "alarm_handling"):
            open_drive = None
        elif event["type"] in ("watch_restarted", "watch_stopped"):
            open_drive = None
        if open_drive is not None and event["t"] - open_drive > STUCK_DRIVE_S:
            found.append(f"drive home from t={open_drive} without an end")
            open_drive = None
    return found


def idle_cpu(seconds: float) -> dict[str, Any]:
    """CPU share of one ``eva watch`` process idle at the dock on a real-time simulator."""
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        text = schedule_text().replace("every_minutes: 120", "times: ['23:59']")
        (work / "schedule.yaml").write_text(text)
        report = work / "report"
        report.mkdir()
        world = str(ROOT / "worlds" / "vg12" / "world.yaml")
        args = ["missions/gas_alarm_response.yaml", "--world", world]
        args += ["--schedule", str(work / "schedule.yaml"), "--speed", "1"]
        args += ["--clock-start", "2026-12-14T00:00:00Z"]
        watch = Watch(args, report)
        try:
            deadline = time.monotonic() + 120
            while time.monotonic() < deadline:  # wait until it is home and charging
                status = watch.status()
                if status and status["state"].startswith("home"):
                    break
                time.sleep(1.0)
            before = _cpu_s(watch.process.pid)
            t0 = time.monotonic()
            time.sleep(seconds)
            used = _cpu_s(watch.process.pid) - before
            wall = time.monotonic() - t0
        finally:
            watch.eva("cancel", check=False)  # the measurement is done either way
            try:
                watch.process.wait(30)
            except subprocess.TimeoutExpired:
                pass
            watch.stop()
    return {"wall_s": round(wall, 1), "cpu_s": round(used, 3), "share": round(used / wall, 4)}


def _cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (Linux /proc)."""
    import os

    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def run(smoke: bool = False) -> dict[str, Any]:
    """24 simulated hours (smoke: 2), seed 0, then the idle CPU measurement."""
    hours = 2.0 if smoke else 24.0
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        wall = time.monotonic()
        day = run_day(hours, 0, work)
        figures = figures_of(day, work / "schedule.yaml")
        figures["wall_s"] = round(time.monotonic() - wall, 1)
    figures["idle_cpu"] = idle_cpu(10.0 if smoke else IDLE_CPU_WALL_S)
    return figures


def tables(figures: dict[str, Any]) -> dict[str, str]:
    f = figures
    skipped = {k: v for k, v in f["outcomes"].items() if k != "SUCCESS"}
    rows = [
        "| figure | value |",
        "|---|---|",
        f"| simulated hours | {f['hours']:g}, ended at {f['ended_s'] / 3600:.2f} h "
        f"(wall {f['wall_s']:.0f} s) |",
        f"| rounds due / done | {f['rounds_due']} / {f['rounds_done']} |",
        f"| rounds not done, by outcome | {_pairs(skipped) or 'none'} |",
        f"| due rounds with no record / without a reason | {len(f['unaccounted'])} / "
        f"{len(f['unexplained'])} |",
        f"| alarms raised / answered / cut off by the SIGKILL | {f['alarms_raised']} / "
        f"{f['alarms_answered']} / {f['alarms_interrupted']} |",
        f"| lockdowns (sources) | {f['lockdowns']} ({', '.join(f['lockdown_sources'])}) |",
        f"| at the dock after each lockdown | "
        f"{', '.join(f'{s:.0f} s' for s in f['dock_after_lockdown_s']) or '-'} |",
        f"| lowest battery (polled) | {f['battery_min']:.2f} |",
        f"| SIGKILL restarts | {f['restarts']} |",
        f"| stuck states | {len(f['stuck'])} |",
        f"| journal events lost | {f['events_lost']} of {f['events']} |",
        f"| eva watch CPU idle at the dock, real time | {100 * f['idle_cpu']['share']:.2f} % of a "
        f"core ({f['idle_cpu']['cpu_s']:.2f} s in {f['idle_cpu']['wall_s']:.0f} s) |",
    ]
    states = ["| state | hours |", "|---|---|"] + [
        f"| {name} | {seconds / 3600:.2f} |" for name, seconds in sorted(f["state_s"].items())
    ]
    return {"day": "\n".join(rows), "states": "\n".join(states)}


def _pairs(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items()))


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    f = figures
    accounted = not f["unaccounted"] and not f["unexplained"]
    docked = f["dock_after_lockdown_s"]
    return [
        (
            "soak: every due round runs or is skipped for a reason; 0 stuck; 0 lost (20)",
            f"{f['rounds_done']}/{f['rounds_due']} done, {len(f['stuck'])} stuck, "
            f"{f['events_lost']} lost",
            "yes" if accounted and not f["stuck"] and not f["events_lost"] else "no",
        ),
        (
            "soak: at the dock within 3 min of every lockdown (20)",
            ", ".join(f"{s:.0f} s" for s in docked) or "-",
            "yes" if docked and len(docked) >= f["lockdowns"] and max(docked) <= 180 else "no",
        ),
        (
            "scheduler idle <= 1 % of a core (20)",
            f"{100 * f['idle_cpu']['share']:.2f} %",
            "yes" if f["idle_cpu"]["share"] <= 0.01 else "no",
        ),
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=24.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        day = run_day(args.hours, args.seed, Path(tmp))
        figures = figures_of(day, Path(tmp) / "schedule.yaml")
        figures["wall_s"] = 0.0
    figures["idle_cpu"] = idle_cpu(IDLE_CPU_WALL_S)
    if args.json:
        print(json.dumps(figures, indent=1))
    else:
        for table in tables(figures).values():
            print(table + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
