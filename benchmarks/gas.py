"""Gas leak location benchmark on vg12: the Kernel DM+V map's source estimate after a
survey route, and the IR camera's triangulation, over several leak positions (issue 6).

Leak 0 is the brief's scenario, (-1.5, 1.0) (2.5 cm from the west wall); leak ``i >= 1``
is drawn from seed ``BASE_SEED + i`` among the room's free cells at least
``LEAK_WALL_CLEARANCE`` from a wall and ``LEAK_STOP_CLEARANCE`` from every survey stop
(so the camera is never inside the plume). Every leak has the brief's sensor model
(spread 2.0 m, noise 0.5). The simulator (seed ``BASE_SEED + i``) drives the inspection
route of the brief with the standard LiDAR and the particle filter on.

* Kernel DM+V: the simulator's robot detector reads the gas at the *true* pose at 2 Hz
  and publishes it with the *estimated* pose, as the robot does; those readings go into
  :class:`eva_missions.perception.gas_map.KernelDMV` over their bounding box plus 1 m
  (as the ``gas_map`` skill does), kernel width by cross-validation, and
  ``source_estimate()`` (cone fit, else centroid) is scored.
* IR: at each distinct checkpoint the robot turns 360 degrees in 30-degree ``rotate``
  goals (as ``ir_scan`` does); each view is rendered with ``render_ir`` at the true pose,
  ``detect_cold_region`` finds the plume and its bearing is added to the *estimated*
  yaw; ``triangulate`` all bearings.

    python benchmarks/gas.py [--leaks 12] [--jobs 2] [--json]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # run as a plain script from anywhere (and in spawned workers)

from benchmarks.perception import ROUTE, drive_route, load_room, run_goal  # noqa: E402
from eva_missions import protocol  # noqa: E402
from eva_missions.perception.gas_map import GasMapParams, KernelDMV  # noqa: E402
from eva_missions.perception.ir import detect_cold_region, triangulate  # noqa: E402
from eva_missions.progress import progress_map  # noqa: E402
from sim_backend.camera import render_ir  # noqa: E402
from sim_backend.gas import GasLeak  # noqa: E402
from sim_backend.simulator import Simulation  # noqa: E402

BASE_SEED = 7000
DEFAULT_LEAKS = 12
BRIEF_LEAK = (-1.5, 1.0)
SPREAD, NOISE = 2.0, 0.5  # the brief's sensor model
LEAK_WALL_CLEARANCE = 0.3  # m
LEAK_STOP_CLEARANCE = 0.6  # m: plume radius 0.3 m plus a margin
MAP_MARGIN = 1.0  # m beyond the readings, as the gas_map skill
IR_STEP_DEG = 30.0
IR_VIEWS = 12  # 360 degrees: a view before each of 11 turns and one after the last
IR_TURN_SPEED = 0.6  # rad/s, as ir_scan
IR_MIN_AREA = 50.0  # px
TARGET_M = 0.3
METHODS = {
    "kernel": "Kernel DM+V source estimate",
    "ir": "IR triangulation, every view (as ir_scan records)",
    "ir_central": "IR triangulation, central view per stop",
}


def survey_stops(route: Sequence[tuple[float, float]] = ROUTE) -> list[tuple[float, float]]:
    """The route's distinct checkpoints, in order (where the IR scans are taken)."""
    stops: list[tuple[float, float]] = []
    for p in route:
        if p not in stops:
            stops.append(p)
    return stops


def leak_position(index: int, base_seed: int = BASE_SEED) -> tuple[float, float]:
    """Leak ``index``: the brief's for 0, else a seeded random free position."""
    if index == 0:
        return BRIEF_LEAK
    _, room = load_room()
    rng = np.random.default_rng(base_seed + index)
    iy, ix = np.nonzero(room.room)
    x, y = room.static.cell_to_world(ix, iy)
    stops = np.array(survey_stops())
    far = np.min(np.hypot(x[:, None] - stops[:, 0], y[:, None] - stops[:, 1]), axis=1)
    ok = (room.clearance[iy, ix] >= LEAK_WALL_CLEARANCE) & (far >= LEAK_STOP_CLEARANCE)
    k = int(rng.choice(np.flatnonzero(ok)))
    jitter = rng.uniform(-0.025, 0.025, 2)
    return (round(float(x[k] + jitter[0]), 3), round(float(y[k] + jitter[1]), 3))


class _GasLog:
    """Step hook: keeps the robot detector's readings (estimated x, y, level) from the
    simulator's outbox and drops the other messages."""

    def __init__(self) -> None:
        self.readings: list[tuple[float, float, float]] = []

    def __call__(self, sim: Simulation) -> None:
        for topic, msg in sim.outbox:
            if topic == "gas":
                self.readings.append((float(msg["x"]), float(msg["y"]), float(msg["level"])))
        sim.outbox.clear()


def ir_scan(sim: Simulation, on_step: _GasLog, tag: str) -> list[tuple[float, float, float, float]]:
    """Turn 360 degrees in ``IR_STEP_DEG`` goals, imaging before each turn and after the
    last; ``(est x, est y, map-frame bearing, |column offset| px)`` of every cold region
    seen (the offset of its centroid from the image centre, to pick the central view)."""
    observations = []
    for view in range(IR_VIEWS):
        if view:
            goal = {"angle": math.radians(IR_STEP_DEG), "speed": IR_TURN_SPEED}
            run_goal(sim, f"{tag}-turn{view}", "rotate", goal, 30.0, on_step, dt=0.05)
        image = render_ir(sim.world.grid, sim.world.obstacles, sim.world.gas_leaks, sim.body.pose)
        region = detect_cold_region(image, min_area=IR_MIN_AREA, hfov_deg=sim.spec.camera_hfov_deg)
        if region is not None:
            x, y, yaw = sim.estimated_pose
            offset = abs(region.cx + 0.5 - image.shape[1] / 2)
            observations.append((x, y, math.remainder(yaw + region.bearing, 2 * math.pi), offset))
    return observations


def _sigma(cov: np.ndarray) -> float:
    """1-sigma of the major axis of a 2x2 covariance (m)."""
    return float(math.sqrt(max(np.linalg.eigvalsh(np.asarray(cov))[-1], 0.0)))


def run_leak(index: int, base_seed: int = BASE_SEED,
             route: Sequence[tuple[float, float]] = ROUTE) -> dict[str, Any]:
    """Survey ``route`` with leak ``index`` (IR scans at its distinct checkpoints); the
    Kernel DM+V and IR estimates and their errors (m), ``None`` where nothing was found."""
    world, _ = load_room()
    leak = leak_position(index, base_seed)
    sim = Simulation(dataclasses.replace(world, gas_leaks=[GasLeak(leak, SPREAD, NOISE)],
                                         obstacles=[]), seed=base_seed + index)
    log = _GasLog()
    done: set[tuple[float, float]] = set()
    bearings: list[tuple[float, float, float]] = []
    central: list[tuple[float, float, float]] = []  # per stop, the view nearest the centre
    views_with_leak: dict[str, int] = {}

    def at_checkpoint(i: int, status: str) -> None:
        if status != protocol.SUCCEEDED or route[i] in done:
            return
        done.add(route[i])
        seen = ir_scan(sim, log, f"ir{i}")
        views_with_leak[str(route[i])] = len(seen)
        bearings.extend(o[:3] for o in seen)
        if seen:
            central.append(min(seen, key=lambda o: o[3])[:3])

    wall0 = time.perf_counter()
    statuses = drive_route(sim, route, on_step=log, at_checkpoint=at_checkpoint)
    readings = np.array(log.readings, dtype=float).reshape(-1, 3)
    lo = readings[:, :2].min(axis=0) - MAP_MARGIN
    hi = readings[:, :2].max(axis=0) + MAP_MARGIN
    mapper = KernelDMV((lo[0], hi[0], lo[1], hi[1]), GasMapParams())
    mapper.add_many(readings[:, :2], readings[:, 2])
    gas_map = mapper.compute()
    source = gas_map.source_estimate()
    tri = triangulate(bearings)
    tri_central = triangulate(central)
    wall = time.perf_counter() - wall0

    def scored(est: Any) -> dict[str, Any] | None:
        if est is None:
            return None
        return {"x": round(est.x, 4), "y": round(est.y, 4),
                "error": float(math.hypot(est.x - leak[0], est.y - leak[1])),
                "sigma": _sigma(est.cov)}

    kernel = scored(source)
    if kernel is not None and source is not None:
        kernel.update(method=source.method, kernel_width=gas_map.kernel_width)
    ir, ir_central = scored(tri), scored(tri_central)
    if ir is not None:
        ir["rays"] = len(bearings)
    if ir_central is not None:
        ir_central["rays"] = len(central)
    return {
        "index": index, "seed": base_seed + index, "leak": list(leak),
        "statuses": statuses, "sim_s": round(sim.t, 1), "wall_s": round(wall, 2),
        "readings": int(len(readings)),
        "readings_with_gas": int(np.count_nonzero(readings[:, 2] > 0)),
        "ir_stops": len(done), "ir_views_with_leak": views_with_leak, "kernel": kernel, "ir": ir,
        "ir_central": ir_central,
    }


def summarise(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean and max error per method (over the leaks it located) and how many it located."""
    out: dict[str, Any] = {"leaks": len(results)}
    for key in METHODS:
        errs = np.array([r[key]["error"] for r in results if r[key] is not None])
        out[key] = {"located": int(errs.size),
                    "mean": float(errs.mean()) if errs.size else math.nan,
                    "max": float(errs.max()) if errs.size else math.nan,
                    "within_target": int(np.count_nonzero(errs <= TARGET_M))}
    return out


def run_benchmark(leaks: int = DEFAULT_LEAKS, jobs: int = 1, base_seed: int = BASE_SEED
                  ) -> dict[str, Any]:
    """Leaks ``0 .. leaks - 1``; ``jobs > 1`` runs them in spawned processes."""
    args = [(i, base_seed) for i in range(leaks)]
    results = progress_map(run_leak, args, jobs, "leaks")
    return {"base_seed": base_seed, "summary": summarise(results), "leaks": results}


def format_tables(result: dict[str, Any]) -> str:
    """Markdown: one row per leak, then the summary with the target."""
    lines = ["| leak | (x, y) | Kernel DM+V error (method, 1-sigma) | IR error, every view "
             "(rays, 1-sigma) | IR error, central views (rays, 1-sigma) |", "|---|---|---|---|---|"]
    for r in result["leaks"]:
        k = r["kernel"]
        cells = [f"{k['error']:.3f} m ({k['method']}, {k['sigma']:.3f})" if k else "none"]
        for ir in (r["ir"], r["ir_central"]):
            cells.append(f"{ir['error']:.3f} m ({ir['rays']}, {ir['sigma']:.3f})" if ir else "none")
        lines.append(f"| {r['index']} | ({r['leak'][0]:.2f}, {r['leak'][1]:.2f}) | "
                     f"{' | '.join(cells)} |")
    s = result["summary"]
    lines += ["", "| method | located | mean error | max error | target |", "|---|---|---|---|---|"]
    for key, name in METHODS.items():
        m = s[key]
        lines.append(f"| {name} | {m['located']}/{s['leaks']} | {m['mean']:.3f} m | "
                     f"{m['max']:.3f} m | <= {TARGET_M} m |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leaks", type=int, default=DEFAULT_LEAKS, help="how many leaks")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (spawned)")
    parser.add_argument("--seed", type=int, default=BASE_SEED, help="base seed of the leaks")
    parser.add_argument("--json", action="store_true", help="print the full result as JSON")
    args = parser.parse_args(argv)
    result = run_benchmark(args.leaks, args.jobs, args.seed)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print(format_tables(result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
