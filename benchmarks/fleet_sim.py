"""Real-time factor of three robots in one simulation (issue 16: at least 20x real time).

``worlds/vg12_fleet``: alpha, bravo and charlie each patrol waypoints of their part of
the vg12 room with ``navigate`` goals, one after another, the full simulator on for each
(standard LiDAR seeing the other robots, particle filter, costmap, planner, controller).

* **in process**: :class:`sim_backend.fleet.Fleet` stepped for ``SIM_S`` sim seconds;
  real-time factor per wall second and per CPU second of this process; the same for
  alpha alone (a fleet of one) in the same run, for the ratio;
* **where the time goes**: one profiled run of the three, its own time (``tottime``)
  summed by module, as shares of the whole;
* **served**: ``eva sim --world worlds/vg12_fleet --speed 1000`` (each robot its own
  backend on one zenoh session, the loop stepping as fast as it can), the patrol goals
  sent over zenoh; sim seconds of ``eva/alpha/clock`` per wall second, and per CPU
  second of the simulator process.

    python benchmarks/fleet_sim.py [--smoke] [--json]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # run as a plain script from anywhere

from eva_missions.protocol import TERMINAL_STATES  # noqa: E402
from sim_backend.fleet import Fleet  # noqa: E402
from sim_backend.world import load_world  # noqa: E402

WORLD = ROOT / "worlds" / "vg12_fleet" / "world.yaml"
RTF_TARGET = 20.0
SIM_S = 120.0
PROFILE_S = 30.0
SERVED_WALL_S = 10.0
# Each robot's patrol in its own part of the room (free, reachable, 0.3 m or more from walls).
PATROLS: dict[str, list[tuple[float, float]]] = {
    "alpha": [(-0.5, 0.5), (-0.9, 2.3), (0.3, 0.4), (-0.5, 1.9)],
    "bravo": [(4.3, -2.0), (3.8, -0.8), (5.0, 0.3), (4.8, -0.3)],
    "charlie": [(2.5, -1.0), (0.8, -0.9), (2.6, -2.2), (1.0, -2.3)],
}
METHOD = "one run of each: in process, profiled, and served over zenoh"


class Patrol:
    """Sends each robot its next waypoint when the last goal ended."""

    def __init__(self, fleet: Fleet) -> None:
        self.fleet = fleet
        self.next = dict.fromkeys(fleet.names, 0)
        self.goals = 0
        self.reached = 0

    def tick(self) -> None:
        for name, sim in self.fleet.sims.items():
            if sim.motion_goal is not None:
                continue
            last = sim.goals.get(f"{name}-{self.next[name] - 1}")
            if last is not None and last.status == "succeeded":
                self.reached += 1
            x, y = PATROLS[name][self.next[name] % len(PATROLS[name])]
            sim.send_goal(f"{name}-{self.next[name]}", "navigate", {"pose": [x, y]})
            self.next[name] += 1
            self.goals += 1


def in_process(names: list[str], sim_s: float) -> dict[str, Any]:
    fleet = Fleet(load_world(WORLD), names)
    patrol = Patrol(fleet)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    while fleet.t < sim_s - 1e-9:
        patrol.tick()
        fleet.step(0.5)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    truth = fleet.truth_record()
    return {
        "robots": len(names),
        "sim_time_s": round(fleet.t, 2),
        "wall_time_s": round(wall, 3),
        "cpu_time_s": round(cpu, 3),
        "real_time_factor": round(fleet.t / wall, 1),
        "real_time_factor_cpu": round(fleet.t / cpu, 1),
        "goals": patrol.goals,
        "reached": patrol.reached,
        "distance_m": round(sum(r["distance_m"] for r in truth["robots"].values()), 2),
        "robot_collisions": len(truth["robot_collisions"]),
        "wall_collisions": sum(r["collisions"] for r in truth["robots"].values()),
    }


# Disjoint parts of a physics step (each a subtree of ``Simulation._substep``, numpy's
# time included where it is called), and the goals' first plans (``send_goal``).
_PARTS = {
    ("simulator.py", "_scan"): "LiDAR scan (walls, obstacles, the other robots)",
    ("simulator.py", "_localise"): "particle filter",
    ("simulator.py", "settle"): "costmap update from the scan",
    ("simulator.py", "_command"): "navigation: replanning, controller, recoveries",
    ("robot.py", "step"): "body: motion, wall and robot contacts",
    ("simulator.py", "send_goal"): "first plan of each goal",
}


def profile(sim_s: float) -> dict[str, Any]:
    """Shares of a profiled run's time by part of the simulation step."""
    fleet = Fleet(load_world(WORLD))
    patrol = Patrol(fleet)
    profiler = cProfile.Profile()
    # Each scan goes into the costmap at once (``Simulation.settle``, from a scan
    # listener), not when the navigator is next used, so that the update is timed apart
    # from navigation: the same work, and the same results, as the deferred update.
    for sim in fleet.sims.values():
        sim.scan_listeners.append(lambda *_, sim=sim: sim.settle())
    profiler.enable()
    while fleet.t < sim_s - 1e-9:
        patrol.tick()
        fleet.step(0.5)
    profiler.disable()
    stats = pstats.Stats(profiler).stats  # type: ignore[attr-defined]
    cum = {(os.path.basename(f), fn): ct for (f, _, fn), (_, _, _, ct, _) in stats.items()}
    total = cum.get(("fleet.py", "step"), 0.0) + cum.get(("fleet_sim.py", "tick"), 0.0)
    shares = {label: cum.get(key, 0.0) / total for key, label in _PARTS.items()}
    shares["rest (odometry, battery, gas, publications, fleet)"] = 1.0 - sum(shares.values())
    return {
        "sim_time_s": round(fleet.t, 2),
        "shares": {k: round(v, 3) for k, v in sorted(shares.items(), key=lambda kv: -kv[1])},
    }


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def served(wall_s: float) -> dict[str, Any]:
    """The real process: three backends on one session, free-running as fast as it can."""
    from eva_missions.backend import Backend
    from eva_missions.transport.session import free_loopback_endpoint, open_session

    endpoint = free_loopback_endpoint()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim_backend",
            "--world",
            str(WORLD),
            "--listen",
            endpoint,
            "--speed",
            "1000",
        ],
        cwd=ROOT,
        stderr=subprocess.DEVNULL,
    )
    try:
        with open_session(connect=[endpoint]) as session:
            robots = {n: Backend(session, n) for n in PATROLS}
            for backend in robots.values():
                backend.connect(30.0)
            for name, backend in robots.items():
                x, y = PATROLS[name][0]
                backend.send_goal("navigate", {"pose": [x, y]})
            alpha = robots["alpha"]
            goals = {name: "" for name in robots}
            sent = dict.fromkeys(robots, 0)
            alpha.advance(0.05)
            t0, wall0, cpu0 = alpha.time, time.perf_counter(), _cpu_s(proc.pid)
            while time.perf_counter() - wall0 < wall_s:
                time.sleep(0.1)
                for name, backend in robots.items():  # the next waypoint when one is done
                    backend.snapshot = backend.call("state")
                    status = backend.goal_status(goals[name]) if goals[name] else None
                    if goals[name] and status and status["status"] not in TERMINAL_STATES:
                        continue
                    x, y = PATROLS[name][sent[name] % len(PATROLS[name])]
                    goals[name], _ = backend.send_goal("navigate", {"pose": [x, y]})
                    sent[name] += 1
            alpha.advance(0.05)
            sim = alpha.time - t0
            wall, cpu = time.perf_counter() - wall0, _cpu_s(proc.pid) - cpu0
            for backend in robots.values():
                backend.close()
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return {
        "goals": sum(sent.values()),
        "sim_time_s": round(sim, 2),
        "wall_time_s": round(wall, 2),
        "cpu_time_s": round(cpu, 2),
        "real_time_factor": round(sim / wall, 1),
        "real_time_factor_cpu": round(sim / cpu, 1) if cpu > 0 else None,
    }


def _warm_up() -> None:
    """The planner's first call imports SciPy (most of a second): not in any timing."""
    fleet = Fleet(load_world(WORLD), ["alpha"])
    Patrol(fleet).tick()
    fleet.step(0.5)


def run(smoke: bool = False) -> dict[str, Any]:
    sim_s = 5.0 if smoke else SIM_S
    _warm_up()
    three = in_process(list(PATROLS), sim_s)
    one = in_process(["alpha"], sim_s)
    return {
        "world": "worlds/vg12_fleet/world.yaml",
        "three": three,
        "one": one,
        "cost_ratio_cpu": round(three["cpu_time_s"] / max(one["cpu_time_s"], 1e-9), 2),
        "profile": profile(2.0 if smoke else PROFILE_S),
        "served": served(2.0 if smoke else SERVED_WALL_S),
    }


def tables(figures: dict[str, Any]) -> dict[str, str]:
    three, one, srv = figures["three"], figures["one"], figures["served"]
    lines = [
        "| figure | three robots | alpha alone |",
        "|---|---|---|",
        f"| sim time | {three['sim_time_s']} s | {one['sim_time_s']} s |",
        f"| real-time factor, in process (wall) | {three['real_time_factor']} | "
        f"{one['real_time_factor']} |",
        f"| the same, per CPU second | {three['real_time_factor_cpu']} | "
        f"{one['real_time_factor_cpu']} |",
        f"| patrol goals sent / reached | {three['goals']} / {three['reached']} | "
        f"{one['goals']} / {one['reached']} |",
        f"| distance driven, all robots | {three['distance_m']} m | {one['distance_m']} m |",
        f"| robot-robot / wall collisions | {three['robot_collisions']} / "
        f"{three['wall_collisions']} | - / {one['wall_collisions']} |",
        f"| served by `eva sim --speed 1000`, patrolling: sim s per wall s | "
        f"{srv['real_time_factor']} ({srv['sim_time_s']} s in {srv['wall_time_s']} s, "
        f"{srv['goals']} goals) | - |",
        f"| the same, per CPU second of the simulator process | "
        f"{srv['real_time_factor_cpu']} | - |",
    ]
    shares = figures["profile"]["shares"]
    prof = ["| where the time goes (three robots, profiled) | share of the time |", "|---|---|"]
    prof += [f"| {part} | {share * 100:.1f} % |" for part, share in shares.items()]
    return {"rtf": "\n".join(lines), "profile": "\n".join(prof)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    three, srv = figures["three"], figures["served"]
    measured = (
        f"{three['real_time_factor']} wall, {three['real_time_factor_cpu']} per CPU s in "
        f"process; {srv['real_time_factor']} served"
    )
    met = three["real_time_factor"] >= RTF_TARGET and srv["real_time_factor"] >= RTF_TARGET
    cpu_met = three["real_time_factor_cpu"] >= RTF_TARGET
    return [
        (
            f"three robots in one simulation >= {RTF_TARGET:g}x real time (16)",
            measured,
            "yes" if met else ("per CPU second only" if cpu_met else "no"),
        )
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--smoke", action="store_true", help="tiny run (seconds)")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    figures = run(args.smoke)
    if args.json:
        print(json.dumps(figures, indent=1))
    else:
        for table in tables(figures).values():
            print(table, end="\n\n")


if __name__ == "__main__":
    main()
