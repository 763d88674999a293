"""Real-time factor and localisation accuracy of the simulator on the mode-4 inspection route.

In process (no zenoh): the vg12 world with LiDAR, localisation and costmap on, the
route's checkpoints driven as ``navigate`` goals one after another (each facing the next
checkpoint), and the RGB camera rendered and PNG-encoded once per second of sim time, as
a mission that photographs would make it. Reported per seed: real-time factor (sim s per
wall s, and per process-CPU s), localisation RMSE and worst error of ``estimated_pose``
against ``body.pose`` sampled at 10 Hz, collisions, sim time to complete, goals reached.

``--eva`` also runs ``eva run missions/route.yaml --report DIR`` (the real protocol and
process, CLI start-up included) and reports its report's ``sim_time_s / wall_time_s``.

    python benchmarks/simulator.py [--seeds 0 1 2] [--eva] [--profile N] [--json]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import math
import os
import platform
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # run as a plain script from anywhere

from eva_missions import protocol  # noqa: E402
from eva_missions.transport.rpc import LOCKSTEP_SPIN_S, SPIN_ENV  # noqa: E402
from eva_missions.transport.session import free_loopback_endpoint  # noqa: E402
from sim_backend import camera  # noqa: E402
from sim_backend.simulator import Simulation  # noqa: E402
from sim_backend.world import load_world  # noqa: E402

CHECKPOINTS: list[tuple[float, float]] = [
    (1.0, -2.3),
    (2.75, -0.8),
    (0.0, 0.0),
    (3.5, 0.25),
    (4.0, -2.35),
    (4.8, -1.0),
    (-0.5, 2.4),
    (0.0, 0.0),
]
SAMPLE_S = 0.1  # truth/estimate comparison at 10 Hz
CAMERA_PERIOD_S = 1.0
GOAL_TIMEOUT_S = 180.0  # sim seconds per checkpoint before the run gives up on it
TICK_S = 0.1  # the executive's tick, one srv/step each in eva run's lockstep loop


def route_goals(start: tuple[float, float]) -> list[tuple[float, float, float]]:
    """Checkpoints with the heading toward the next one (the last keeps the last leg's)."""
    poses: list[tuple[float, float, float]] = []
    for i, (x, y) in enumerate(CHECKPOINTS):
        nxt = CHECKPOINTS[i + 1] if i + 1 < len(CHECKPOINTS) else None
        if nxt is not None:
            yaw = math.atan2(nxt[1] - y, nxt[0] - x)
        else:
            px, py = CHECKPOINTS[i - 1] if i else start
            yaw = math.atan2(y - py, x - px)
        poses.append((x, y, yaw))
    return poses


def run_route(seed: int, world_path: Path | None = None, photos: bool = True) -> dict[str, Any]:
    """Drive the whole route once in process; the figures of the module docstring
    (``photos=False``: no camera, the simulation's own cost as ``eva run`` of the route
    pays it)."""
    world = load_world(world_path or ROOT / "worlds" / "vg12" / "world.yaml")
    sim = Simulation(world, seed=seed)
    sq_err: list[float] = []
    worst, reached, next_photo, photos_taken = 0.0, 0, CAMERA_PERIOD_S, 0
    wall0, cpu0 = time.perf_counter(), time.process_time()
    for i, goal in enumerate(route_goals(world.start[:2])):
        gid = f"cp{i}"
        reason = sim.send_goal(gid, "navigate", {"pose": list(goal)})
        if reason is not None:
            continue
        t_end = sim.t + GOAL_TIMEOUT_S
        while sim.goals[gid].status not in protocol.TERMINAL_STATES and sim.t < t_end:
            sim.step(SAMPLE_S)
            sim.outbox.clear()  # nobody subscribes here; the server would drain it
            (ex, ey, _), (tx, ty, _) = sim.estimated_pose, sim.body.pose
            err = math.hypot(ex - tx, ey - ty)
            sq_err.append(err * err)
            worst = max(worst, err)
            if photos and sim.t + 1e-9 >= next_photo:
                camera.encode_png(camera.render_rgb(world.grid, world.obstacles, sim.body.pose))
                photos_taken += 1
                next_photo += CAMERA_PERIOD_S
        reached += sim.goals[gid].status == protocol.SUCCEEDED
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    return {
        "seed": seed,
        "goals": len(CHECKPOINTS),
        "reached": reached,
        "sim_time_s": round(sim.t, 2),
        "wall_time_s": round(wall, 3),
        "cpu_time_s": round(cpu, 3),
        "real_time_factor": round(sim.t / wall, 1),
        "real_time_factor_cpu": round(sim.t / cpu, 1),
        "loc_rmse_m": round(math.sqrt(sum(sq_err) / max(len(sq_err), 1)), 4),
        "loc_max_error_m": round(worst, 4),
        "collisions": sim.body.collisions,
        "distance_m": round(sim.body.distance, 2),
        "photos": photos_taken,
    }


def run_eva(seed: int, spin: bool = True) -> dict[str, Any]:
    """``eva run missions/route.yaml`` through the real protocol; its report's figures,
    and where the process's wall time goes: start-up (process start to the journal's
    first event), the mission loop, and report and teardown (the journal's
    ``mission_end`` to the process's exit), found by watching the journal every 2 ms
    (reading only what was appended: the watcher must not take the CPU the run needs).
    ``spin=False``: lockstep's waits block at once (``EVA_LOCKSTEP_SPIN_S=0``), for the
    comparison."""
    with tempfile.TemporaryDirectory() as tmp:
        journal = Path(tmp) / "events.jsonl"
        wall0 = time.perf_counter()
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "eva_missions.cli",
                "run",
                "missions/route.yaml",
                "--report",
                tmp,
                "--seed",
                str(seed),
                # The control endpoint of a plain `eva run` (a router session), on a
                # free port so that the run cannot meet another executive's.
                "--control",
                free_loopback_endpoint(),
            ],
            cwd=ROOT,
            env={**os.environ, SPIN_ENV: str(LOCKSTEP_SPIN_S if spin else 0.0)},
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        first = ended = None
        seen = b""  # the journal read so far: each poll reads only what was appended
        while proc.poll() is None:
            if ended is None and journal.exists():
                before = len(seen)
                with journal.open("rb") as handle:
                    handle.seek(before)
                    seen += handle.read()
                if first is None and seen:
                    first = time.perf_counter()
                if seen.find(b'"mission_end"', max(before - 16, 0)) >= 0:
                    ended = time.perf_counter()
            time.sleep(0.002)
        exited = time.perf_counter()
        stderr = proc.stderr.read() if proc.stderr else ""
        process_wall = exited - wall0
        path = Path(tmp) / "report.json"
        if not path.exists():
            return {"seed": seed, "error": stderr.strip()[-500:], "rc": proc.returncode}
        report = json.loads(path.read_text())
    sim_t, wall = float(report["sim_time_s"]), float(report["wall_time_s"])
    return {
        "seed": seed,
        "rc": proc.returncode,
        "status": report.get("status"),
        "sim_time_s": sim_t,
        "wall_time_s": wall,
        "real_time_factor": round(sim_t / wall, 1) if wall > 0 else None,
        "process_wall_s": round(process_wall, 2),
        "real_time_factor_process": round(sim_t / process_wall, 1),
        "startup_s": round(first - wall0, 3) if first else None,
        "report_and_teardown_s": round(exited - ended, 3) if ended else None,
    }


def profile(seed: int, top: int) -> str:
    """cProfile of one in-process route, the ``top`` functions by own time."""
    prof = cProfile.Profile()
    prof.runcall(run_route, seed)
    out = tempfile.SpooledTemporaryFile(mode="w+")
    stats = pstats.Stats(prof, stream=out)  # type: ignore[arg-type]
    stats.sort_stats("tottime").print_stats(top)
    out.seek(0)
    return out.read()


def _summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    def mean(key: str) -> float:
        return round(sum(r[key] for r in runs) / len(runs), 4)

    return {
        "mean_real_time_factor": round(
            sum(r["sim_time_s"] for r in runs) / sum(r["wall_time_s"] for r in runs), 1
        ),
        "mean_real_time_factor_cpu": round(
            sum(r["sim_time_s"] for r in runs) / sum(r["cpu_time_s"] for r in runs), 1
        ),
        "mean_loc_rmse_m": mean("loc_rmse_m"),
        "max_loc_error_m": max(r["loc_max_error_m"] for r in runs),
        "mean_sim_time_s": mean("sim_time_s"),
        "collisions": sum(r["collisions"] for r in runs),
        "all_reached": all(r["reached"] == r["goals"] for r in runs),
    }


METHOD = (
    "one route per seed, in process and through eva run, each seed's eva run also with "
    "lockstep's waits blocking at once, right after"
)
RTF_TARGET, RMSE_TARGET = 50.0, 0.05
OVERHEAD_TARGET_S = 0.8
LOOP_TARGET, PROCESS_TARGET = 100.0, 60.0  # issue 14: eva run's mission loop, whole process


def run(smoke: bool = False) -> dict[str, Any]:
    """Seeds 0, 1, 2 in process and through ``eva run`` (smoke: seed 0 in process)."""
    seeds = [0] if smoke else [0, 1, 2]
    runs = [run_route(s) for s in seeds]
    for r in runs:  # the same route without the camera: what a tick of eva run steps
        bare = run_route(r["seed"], photos=False)
        r["step_ms_per_tick"] = _ms_per_tick(bare["wall_time_s"], bare["sim_time_s"])
    result: dict[str, Any] = {
        "world": "worlds/vg12/world.yaml",
        "in_process": {"runs": runs, **_summary(runs)},
    }
    result["eva_run"], result["eva_run_no_spin"] = [], []
    for s in [] if smoke else seeds:  # interleaved, so that both see the same machine
        result["eva_run"].append(run_eva(s))
        result["eva_run_no_spin"].append(run_eva(s, spin=False))
    for r in result["eva_run"] + result["eva_run_no_spin"]:
        if r.get("wall_time_s"):
            r["loop_ms_per_tick"] = _ms_per_tick(r["wall_time_s"], r["sim_time_s"])
    return result


def _ms_per_tick(wall_s: float, sim_s: float) -> float:
    """Wall milliseconds per executive tick of sim time."""
    return round(1e3 * wall_s / (sim_s / TICK_S), 3)


def tables(figures: dict[str, Any]) -> dict[str, str]:
    runs = figures["in_process"]["runs"]
    eva = {r["seed"]: r for r in figures["eva_run"]}
    no_spin = {r["seed"]: r for r in figures.get("eva_run_no_spin", [])}
    head = "| figure | " + " | ".join(f"seed {r['seed']}" for r in runs) + " |"
    lines = [head, "|---|" + "---|" * len(runs)]

    def row(label: str, cell) -> None:
        lines.append(f"| {label} | " + " | ".join(cell(r) for r in runs) + " |")

    def eva_cell(key: str):
        return lambda r: str(eva.get(r["seed"], {}).get(key, "-"))

    row("checkpoints reached", lambda r: f"{r['reached']}/{r['goals']}")
    row("real-time factor, in process (wall)", lambda r: str(r["real_time_factor"]))
    row("the same, per CPU second", lambda r: str(r["real_time_factor_cpu"]))
    row(
        "real-time factor, `eva run missions/route.yaml` (mission loop)",
        eva_cell("real_time_factor"),
    )
    row("the same, whole process with start-up and teardown", eva_cell("real_time_factor_process"))
    row(
        "per 0.1 s tick: the simulation's own step, no camera, in process (ms)",
        lambda r: str(r.get("step_ms_per_tick", "-")),
    )
    row("per 0.1 s tick: `eva run`'s mission loop (ms)", eva_cell("loop_ms_per_tick"))

    def spin_gain(r: dict[str, Any]) -> str:
        on, off = eva.get(r["seed"], {}), no_spin.get(r["seed"], {})
        if not on.get("real_time_factor") or not off.get("real_time_factor"):
            return "-"
        return (
            f"{off['real_time_factor']} ({on['real_time_factor'] / off['real_time_factor']:.2f}x)"
        )

    row(
        "mission loop with lockstep's waits blocking at once (`EVA_LOCKSTEP_SPIN_S=0`; "
        "gain of the spin)",
        spin_gain,
    )
    row("start-up: process start to the first journal event (s)", eva_cell("startup_s"))
    row("report and teardown: `mission_end` to exit (s)", eva_cell("report_and_teardown_s"))
    row(
        "localisation RMSE / worst",
        lambda r: f"{r['loc_rmse_m']:.3f} / {r['loc_max_error_m']:.3f} m",
    )
    row("collisions", lambda r: str(r["collisions"]))
    return {"route": "\n".join(lines)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    s = figures["in_process"]
    evas = [r["real_time_factor"] for r in figures["eva_run"] if r.get("real_time_factor")]
    measured = f"{s['mean_real_time_factor']} in process"
    if evas:
        measured = f"{min(evas)}-{max(evas)} through `eva run`, " + measured
    rtf = min(evas) if evas else s["mean_real_time_factor"]
    rows = [
        (
            f"real-time factor >= {RTF_TARGET:g} on the inspection route (3)",
            measured,
            "yes" if rtf >= RTF_TARGET else "no",
        ),
        (
            f"localisation RMSE <= {RMSE_TARGET} m on the route (3)",
            f"{s['mean_loc_rmse_m']:.3f} m (worst {s['max_loc_error_m']:.3f} m)",
            "yes" if s["mean_loc_rmse_m"] <= RMSE_TARGET else "no",
        ),
    ]
    for key, target, what in (
        ("real_time_factor", LOOP_TARGET, "mission loop"),
        ("real_time_factor_process", PROCESS_TARGET, "whole process"),
    ):
        values = [r[key] for r in figures["eva_run"] if r.get(key)]
        if values:
            rows.append(
                (
                    f"`eva run` of the route, {what} >= {target:g}x real time (14)",
                    f"{min(values)}-{max(values)}",
                    "yes" if min(values) >= target else "no",
                )
            )
    overheads = [
        r["startup_s"] + r["report_and_teardown_s"]
        for r in figures["eva_run"]
        if r.get("startup_s") is not None and r.get("report_and_teardown_s") is not None
    ]
    if overheads:
        rows.append(
            (
                f"`eva run`: start-up, report and teardown <= {OVERHEAD_TARGET_S:g} s (14)",
                f"{min(overheads):.2f}-{max(overheads):.2f} s",
                "yes" if max(overheads) <= OVERHEAD_TARGET_S else "no",
            )
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--eva", action="store_true", help="also run the route via `eva run`")
    parser.add_argument(
        "--profile",
        type=int,
        metavar="N",
        default=0,
        help="print the N hottest functions of one route (first seed)",
    )
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    if args.profile:
        print(profile(args.seeds[0], args.profile))
        return 0
    runs = [run_route(s) for s in args.seeds]
    result: dict[str, Any] = {
        "machine": f"{platform.machine()}, {platform.processor() or 'cpu'}, "
        f"Python {platform.python_version()}",
        "world": "worlds/vg12/world.yaml",
        "in_process": {"runs": runs, **_summary(runs)},
    }
    if args.eva:
        result["eva_run"] = [run_eva(s) for s in args.seeds]
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print("in process (LiDAR, MCL, costmap, camera 1 Hz):")
    for r in runs:
        print(
            f"  seed {r['seed']}: {r['reached']}/{r['goals']} goals, {r['sim_time_s']} s sim "
            f"in {r['wall_time_s']} s wall ({r['cpu_time_s']} s CPU): RTF "
            f"{r['real_time_factor']} (CPU {r['real_time_factor_cpu']}), loc RMSE "
            f"{r['loc_rmse_m']} m, worst {r['loc_max_error_m']} m, "
            f"{r['collisions']} collisions"
        )
    s = result["in_process"]
    print(
        f"  mean RTF {s['mean_real_time_factor']} (CPU {s['mean_real_time_factor_cpu']}), "
        f"mean RMSE {s['mean_loc_rmse_m']} m, worst {s['max_loc_error_m']} m"
    )
    for r in result.get("eva_run", []):
        if "error" in r:
            print(f"  eva run seed {r['seed']}: failed (rc {r['rc']}): {r['error']}")
            continue
        print(
            f"  eva run seed {r['seed']}: {r['status']}, {r['sim_time_s']} s sim in "
            f"{r['wall_time_s']} s wall: RTF {r['real_time_factor']} "
            f"(whole process {r['process_wall_s']} s: {r['real_time_factor_process']})"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
