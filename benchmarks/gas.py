"""Gas leak location benchmark on vg12: Kernel DM+V (mean and variance maps) and a model
fit, and the IR camera's triangulation, over 12 leak positions, on the simulator's
*filament* plume (issue 21; the estimators do not know that model).

Leak 0 is the brief's scenario, (-1.5, 1.0) (2.5 cm from the west wall); leak ``i >= 1``
is drawn from seed ``BASE_SEED + i`` among the room's free cells at least
``LEAK_WALL_CLEARANCE`` from a wall and ``LEAK_STOP_CLEARANCE`` from every survey stop.
Every leak is ``model: filament`` with the simulator's defaults (a slow 0.15 m/s draft
along +x meandering by 25 degrees, small-scale turbulence, puffs growing, a detector
with 2 s rise and 8 s recovery, reading noise 0.5): intermittent, carried downwind, not
the estimator's cone. ``--model cone`` runs the brief's cone instead, for comparison.
The simulator (seed ``BASE_SEED + i``) drives the inspection route of the brief with
the standard LiDAR and the particle filter on.

* Kernel DM+V: the robot's detector is read at the *true* pose at 2 Hz and published
  with the *estimated* pose, as the robot does; the readings go into
  :class:`eva_missions.perception.gas_map.KernelDMV` over their bounding box plus 1 m
  (as the ``gas_map`` skill does), kernel width by cross-validation. Scored: the
  centroid of the mean map's peak, the centroid of the variance map's peak, the cone
  model fit (least squares, whatever its checks say), and "auto" (what the skill
  reports: the fit if it passes its checks, else the mean centroid).
* IR: at each distinct checkpoint the robot turns 360 degrees in 30-degree ``rotate``
  goals (as ``ir_scan`` does); each view is rendered from the simulator's gas field at
  the true pose (the same puffs the detector reads), ``detect_cold_region`` finds the
  plume and its bearing is added to the *estimated* yaw; ``triangulate`` the bearings
  (every view, and the view nearest the image centre per stop).
* Search: after the survey, the ``gas_search`` skill's compass search with its defaults
  (:func:`search_source`), from the estimate the skill starts from (the mean centroid): the
  robot stands at rings of places for the skill's dwell, reading the detector as above.

    python benchmarks/gas.py [--leaks 12] [--jobs 2] [--model filament|cone] [--json]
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
from eva_missions.geometry import wrap_angle  # noqa: E402
from eva_missions.perception.gas_map import GasMapParams, KernelDMV  # noqa: E402
from eva_missions.perception.gas_search import SourceSearch  # noqa: E402
from eva_missions.perception.ir import detect_cold_region, triangulate  # noqa: E402
from eva_missions.progress import progress_map  # noqa: E402
from sim_backend.camera import render_ir  # noqa: E402
from sim_backend.gas import GasLeak  # noqa: E402
from sim_backend.simulator import Simulation  # noqa: E402
from skills.gas_search import GasSearch  # noqa: E402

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
TARGET_M = 0.5  # issue 21, on the filament plume (issue 6 had 0.3 m on the cone)
MODEL = "filament"
METHODS = {
    "search": "gas_search: the compass search from the mean centroid (survey, then search)",
    "kernel": "Kernel DM+V, as the gas_map skill reports (cone fit if it passes, else mean)",
    "mean": "Kernel DM+V mean map, centroid of its peak",
    "variance": "Kernel DM+V variance map, centroid of its peak",
    "cone": "cone model fit to the readings (least squares)",
    "ir": "IR triangulation, every view (as ir_scan records)",
    "ir_central": "IR triangulation, central view per stop",
}
METHOD = "one simulated survey per leak"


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
        image = render_ir(sim.world.grid, sim.world.obstacles, sim.gas, sim.body.pose)
        region = detect_cold_region(image, min_area=IR_MIN_AREA, hfov_deg=sim.spec.camera_hfov_deg)
        if region is not None:
            x, y, yaw = sim.estimated_pose
            offset = abs(region.cx + 0.5 - image.shape[1] / 2)
            observations.append((x, y, wrap_angle(yaw + region.bearing), offset))
    return observations


def _skill_default(name: str) -> Any:
    arg = GasSearch.manifest.arg(name)
    assert arg is not None
    return arg.default


def search_source(
    sim: Simulation, log: _GasLog, start: tuple[float, float], rounds: int | None = None
) -> SourceSearch:
    """The ``gas_search`` skill's search, with its defaults (``rounds`` overrides its
    ``max_rounds``), driven on the simulator: a navigate goal to each place (tolerance
    0.1 m, as the skill), then the detector read for the dwell; a place the robot cannot
    reach is skipped."""
    search = SourceSearch(
        start,
        radius=_skill_default("radius"),
        min_radius=_skill_default("min_radius"),
        max_rounds=rounds or _skill_default("max_rounds"),
    )
    dwell, k = float(_skill_default("dwell")), 0
    while not search.done:
        place = search.next_point()
        goal = {"pose": [place[0], place[1]], "tolerance": 0.1}
        status = run_goal(sim, f"search{k}", "navigate", goal, 120.0, log)
        k += 1
        if status != protocol.SUCCEEDED:
            search.skipped(place)
            continue
        first, end = len(log.readings), sim.t + dwell
        while sim.t < end - 1e-9:
            sim.step(0.5)
            log(sim)
        levels = [r[2] for r in log.readings[first:]]
        if levels:
            search.measured(place, float(np.mean(levels)), len(levels))
        else:
            search.skipped(place)
    return search


def _sigma(cov: np.ndarray) -> float:
    """1-sigma of the major axis of a 2x2 covariance (m)."""
    return float(math.sqrt(max(np.linalg.eigvalsh(np.asarray(cov))[-1], 0.0)))


def run_leak(
    index: int,
    base_seed: int = BASE_SEED,
    route: Sequence[tuple[float, float]] = ROUTE,
    model: str = MODEL,
    search_rounds: int | None = None,
) -> dict[str, Any]:
    """Survey ``route`` with leak ``index`` (IR scans at its distinct checkpoints), then
    search from the mean centroid (``search_rounds``: at most that many rings); the
    Kernel DM+V, IR and search estimates and their errors (m), ``None`` where nothing was
    found."""
    world, _ = load_room()
    leak = leak_position(index, base_seed)
    gas = GasLeak(leak, SPREAD, NOISE, model=model)
    sim = Simulation(
        dataclasses.replace(world, gas_leaks=[gas], obstacles=[]), seed=base_seed + index
    )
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
    estimates = {m: gas_map.source_estimate(m) for m in ("auto", "centroid", "variance", "cone")}
    tri = triangulate(bearings)
    tri_central = triangulate(central)
    survey_sim_s = sim.t
    start = estimates["centroid"]  # as the skill: the map's model-free estimate
    search = None
    if start is not None:
        search = search_source(sim, log, (start.x, start.y), search_rounds)
    wall = time.perf_counter() - wall0

    def scored(est: Any) -> dict[str, Any] | None:
        if est is None:
            return None
        return {
            "x": round(est.x, 4),
            "y": round(est.y, 4),
            "error": float(math.hypot(est.x - leak[0], est.y - leak[1])),
            "sigma": _sigma(est.cov),
        }

    source = estimates["auto"]
    kernel = scored(source)
    if kernel is not None and source is not None:
        kernel.update(method=source.method, kernel_width=gas_map.kernel_width)
    maps = _map_figures(gas_map, leak)
    ir, ir_central = scored(tri), scored(tri_central)
    if ir is not None:
        ir["rays"] = len(bearings)
    if ir_central is not None:
        ir_central["rays"] = len(central)
    found = None
    if search is not None:
        sx, sy = search.estimate
        found = {
            "x": round(sx, 4),
            "y": round(sy, 4),
            "error": float(math.hypot(sx - leak[0], sy - leak[1])),
            "rounds": search.rounds,
            "places": len(search.history),
            "search_sim_s": round(sim.t - survey_sim_s, 1),
        }
    return {
        "index": index,
        "seed": base_seed + index,
        "leak": list(leak),
        "statuses": statuses,
        "sim_s": round(sim.t, 1),
        "survey_sim_s": round(survey_sim_s, 1),
        "wall_s": round(wall, 2),
        "readings": int(len(readings)),
        "readings_with_gas": int(np.count_nonzero(readings[:, 2] > 0)),
        "ir_stops": len(done),
        "ir_views_with_leak": views_with_leak,
        "search": found,
        "kernel": kernel,
        "ir": ir,
        "ir_central": ir_central,
        "mean": scored(estimates["centroid"]),
        "variance": scored(estimates["variance"]),
        "cone": scored(estimates["cone"]),
        "maps": maps,
        "model": model,
        "readings_max": round(float(readings[:, 2].max()), 2) if len(readings) else None,
    }


def _map_figures(gas_map: Any, leak: tuple[float, float]) -> dict[str, Any]:
    """Where the mean and variance maps peak, their peak values, and the mean map's value
    in the cell of the leak (a map that carries the gas downwind is low there)."""
    gx, gy = gas_map.cell_centres()
    out: dict[str, Any] = {"kernel_width": gas_map.kernel_width}
    for name in ("mean", "variance"):
        grid = getattr(gas_map, name)
        iy, ix = np.unravel_index(int(np.argmax(grid)), grid.shape)
        px, py = float(gx[iy, ix]), float(gy[iy, ix])
        out[name] = {
            "peak": round(float(grid.max()), 3),
            "at": [round(px, 3), round(py, 3)],
            "peak_error": round(math.hypot(px - leak[0], py - leak[1]), 3),
        }
    mean_at, var_at = gas_map.value_at(np.array([leak[0]]), np.array([leak[1]]))
    out["mean_at_leak"], out["variance_at_leak"] = (
        round(float(mean_at[0]), 3),
        round(float(var_at[0]), 3),
    )
    return out


def summarise(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean and max error per method (over the leaks it located) and how many it located."""
    out: dict[str, Any] = {"leaks": len(results)}
    for key in METHODS:
        errs = np.array([r[key]["error"] for r in results if r[key] is not None])
        out[key] = {
            "located": int(errs.size),
            "mean": float(errs.mean()) if errs.size else math.nan,
            "max": float(errs.max()) if errs.size else math.nan,
            "within_target": int(np.count_nonzero(errs <= TARGET_M)),
        }
    return out


def run_benchmark(
    leaks: int = DEFAULT_LEAKS, jobs: int = 1, base_seed: int = BASE_SEED, model: str = MODEL
) -> dict[str, Any]:
    """Leaks ``0 .. leaks - 1``; ``jobs > 1`` runs them in spawned processes."""
    args = [(i, base_seed, ROUTE, model) for i in range(leaks)]
    results = progress_map(run_leak, args, jobs, "leaks")
    return {
        "base_seed": base_seed,
        "model": model,
        "target_m": TARGET_M,
        "summary": summarise(results),
        "leaks": results,
    }


def run(smoke: bool = False) -> dict[str, Any]:
    """The 12 leaks on the filament plume, two worker processes (smoke: leak 0 surveyed
    from two stops)."""
    if smoke:
        result = run_leak(0, route=[(-0.5, 2.4), (0.0, 0.0)], model="cone", search_rounds=1)
        return {
            "base_seed": BASE_SEED,
            "model": MODEL,
            "target_m": TARGET_M,
            "summary": summarise([result]),
            "leaks": [result],
        }
    return run_benchmark(DEFAULT_LEAKS, jobs=2)


def _cell(est: dict[str, Any] | None, extra: str = "") -> str:
    return f"{est['error']:.2f} m{extra}" if est else "none"


def _search_cell(found: dict[str, Any] | None) -> str:
    return _cell(found, f" ({found['rounds']}, {found['places']})" if found else "")


def tables(figures: dict[str, Any]) -> dict[str, str]:
    """Per leak: every method's error and the maps' peaks; then the summary."""
    lines = [
        "| leak | (x, y) | readings with gas (max) | mean map: peak (its error) | variance map: "
        "peak (its error) | skill (method) | mean centroid | variance centroid | cone fit "
        "| IR every view (rays) | IR central (rays) | search (rounds, places) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in figures["leaks"]:
        m, k, ir = r["maps"], r["kernel"], r["ir"]
        cells = [
            f"{r['index']}",
            f"({r['leak'][0]:.2f}, {r['leak'][1]:.2f})",
            f"{r['readings_with_gas']}/{r['readings']} ({r['readings_max']})",
            f"{m['mean']['peak']:.1f} ({m['mean']['peak_error']:.2f} m)",
            f"{m['variance']['peak']:.1f} ({m['variance']['peak_error']:.2f} m)",
            _cell(k, f" ({k['method']})" if k else ""),
            _cell(r["mean"]),
            _cell(r["variance"]),
            _cell(r["cone"]),
            _cell(ir, f" ({ir['rays']})" if ir else ""),
            _cell(r["ir_central"]),
            _search_cell(r.get("search")),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    s = figures["summary"]
    target = figures["target_m"]
    summary_lines = [
        f"| method | located | mean error | max error | within {target} m |",
        "|---|---|---|---|---|",
    ]
    for key, name in METHODS.items():
        e = s[key]
        summary_lines.append(
            f"| {name} | {e['located']}/{s['leaks']} | {e['mean']:.3f} m | {e['max']:.3f} m | "
            f"{e['within_target']}/{s['leaks']} |"
        )
    return {"leaks": "\n".join(lines), "summary": "\n".join(summary_lines)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    s, target = figures["summary"], figures["target_m"]
    rows = []
    for key, name in (
        ("search", "gas_search after the survey"),
        ("kernel", "Kernel DM+V (skill)"),
        ("variance", "variance map"),
        ("ir_central", "IR, central views"),
    ):
        e = s[key]
        ok = e["located"] == s["leaks"] and e["max"] <= target
        rows.append(
            (
                f"gas source error <= {target} m on the {figures['model']} plume (21): {name}",
                f"mean {e['mean']:.2f} m, max {e['max']:.2f} m "
                f"({e['located']}/{s['leaks']} located)",
                "yes" if ok else f"no ({e['within_target']}/{s['leaks']} within)",
            )
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--leaks", type=int, default=DEFAULT_LEAKS, help="how many leaks")
    parser.add_argument("--jobs", type=int, default=1, help="worker processes (spawned)")
    parser.add_argument("--seed", type=int, default=BASE_SEED, help="base seed of the leaks")
    parser.add_argument("--model", choices=("filament", "cone"), default=MODEL)
    parser.add_argument("--json", action="store_true", help="print the full result as JSON")
    args = parser.parse_args(argv)
    if args.leaks < 1 or args.jobs < 1:
        parser.error("--leaks and --jobs must be at least 1")
    result = run_benchmark(args.leaks, args.jobs, args.seed, args.model)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        made = tables(result)
        print(made["leaks"] + "\n\n" + made["summary"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
