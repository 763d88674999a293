"""Is a lost robot flagged, and a tracking one left alone? The particle filter's
``diverged`` flag with and without beams through mapped walls counted (``caster``).

In process (no zenoh), vg12, the standard LiDAR and odometry. Two measurements, each for
the filter as the simulator builds it (the map caster: beams that pass through a mapped
wall at the estimate count as a sign of being lost) and for the same filter without it
(spread and measurement fit alone), in one run:

* **kidnaps**: a ``navigate`` goal toward (2.75, -0.8); at time ``t_k`` into it the
  robot is carried to (4.5, -2.0, yaw 2.0) without telling localisation; flagged when,
  within 40 s after, ``diverged`` turns true or the simulator counts an episode (a
  relocalisation: the estimate jumped to the robot at once, the flag never rose). That
  is what the executive journals as ``localisation_diverged``. Seeds 0 and 1, eight
  ``t_k`` each.
* **false alarms**: the inspection route of ``benchmarks/simulator.py`` driven normally,
  seeds 0-3: the divergence episodes the simulator counted, and the share of 0.05 s
  steps flagged. The filter should not cry wolf while it tracks.

    python benchmarks/localisation.py [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # run as a plain script from anywhere

from benchmarks.simulator import route_goals  # noqa: E402
from eva_missions import protocol  # noqa: E402
from sim_backend.localisation import ParticleFilter  # noqa: E402
from sim_backend.simulator import Simulation  # noqa: E402
from sim_backend.world import World, load_world  # noqa: E402

METHOD = "one run per case, both filters on the same seeds"
WORLD = ROOT / "worlds" / "vg12" / "world.yaml"
KIDNAP_GOAL = (2.75, -0.8)
KIDNAP_TO = (4.5, -2.0, 2.0)
KIDNAP_TIMES_S = (0.3, 0.6, 1.0, 1.5, 2.0, 3.0, 5.0, 8.0)
FLAG_WITHIN_S = 40.0
STEP_S = 0.05
ROUTE_TIMEOUT_S = 400.0
VARIANTS = ("beams through walls", "spread and fit only")


def simulation(world: World, seed: int, variant: str) -> Simulation:
    """The simulator's own filter, or (``spread and fit only``) one built without the
    map caster on the same map, seed and start."""
    sim = Simulation(world, seed=seed)
    if variant == VARIANTS[1]:
        sim.localisation = ParticleFilter(world.grid, rng=sim.rng)
        sim.localisation.initialise(world.start)
    return sim


def kidnap(
    world: World, seed: int, after_s: float, variant: str, within_s: float
) -> dict[str, Any]:
    """``flagged_after_s``: seconds from the kidnap to the first ``diverged`` or counted
    episode (None if not within ``within_s``). A filter already flagged at the kidnap
    (``lost_before``) says nothing about the kidnap: that case is not measured."""
    sim = simulation(world, seed, variant)
    sim.send_goal("g", "navigate", {"pose": list(KIDNAP_GOAL)})
    while sim.t < after_s:
        sim.step(STEP_S)
    case: dict[str, Any] = {
        "seed": seed,
        "after_s": after_s,
        "lost_before": sim.lost,
        "flagged_after_s": None,
    }
    if sim.lost:
        return case
    sim.kidnap(KIDNAP_TO)
    kidnapped_at, episodes = sim.t, sim.divergences
    while sim.t < kidnapped_at + within_s:
        sim.step(STEP_S)
        if sim.lost or sim.divergences > episodes:
            case["flagged_after_s"] = round(sim.t - kidnapped_at, 2)
            case["relocalised"] = not sim.lost
            break
    return case


def route(world: World, seed: int, variant: str, legs: int | None) -> dict[str, Any]:
    """The inspection route driven normally: episodes counted and steps flagged."""
    sim = simulation(world, seed, variant)
    steps = flagged = reached = 0
    goals = route_goals(world.start[:2])[:legs]
    for i, goal in enumerate(goals):
        gid = f"cp{i}"
        if sim.send_goal(gid, "navigate", {"pose": list(goal)}) is not None:
            continue
        while sim.goals[gid].status not in protocol.TERMINAL_STATES and sim.t < ROUTE_TIMEOUT_S:
            sim.step(STEP_S)
            steps += 1
            flagged += sim.lost
        reached += sim.goals[gid].status == protocol.SUCCEEDED
    return {
        "seed": seed,
        "reached": f"{reached}/{len(goals)}",
        "episodes": sim.divergences,
        "flagged_share": round(flagged / max(steps, 1), 4),
        "sim_time_s": round(sim.t, 1),
    }


def run(smoke: bool = False) -> dict[str, Any]:
    """Both filters on the kidnaps and routes above (smoke: one kidnap, one short leg)."""
    world = load_world(WORLD)
    seeds = (0,) if smoke else (0, 1)
    times = KIDNAP_TIMES_S[:1] if smoke else KIDNAP_TIMES_S
    within = 5.0 if smoke else FLAG_WITHIN_S
    route_seeds, legs = ((0,), 1) if smoke else ((0, 1, 2, 3), None)
    figures: dict[str, Any] = {"world": "worlds/vg12/world.yaml", "variants": {}}
    for variant in VARIANTS:
        kidnaps = [kidnap(world, s, t, variant, within) for s in seeds for t in times]
        routes = [route(world, s, variant, legs) for s in route_seeds]
        figures["variants"][variant] = {"kidnaps": kidnaps, "routes": routes}
    return figures


def _flagged(kidnaps: list[dict[str, Any]]) -> list[float]:
    return [k["flagged_after_s"] for k in kidnaps if k["flagged_after_s"] is not None]


def _measured(kidnaps: list[dict[str, Any]]) -> int:
    """Kidnaps of a filter that was tracking (not flagged) when the robot was carried."""
    return sum(not k["lost_before"] for k in kidnaps)


def tables(figures: dict[str, Any]) -> dict[str, str]:
    lines = [
        "| filter | flagged lost before the kidnap | "
        f"kidnaps flagged within {FLAG_WITHIN_S:g} s | "
        "time to flag, median / worst | false episodes on the routes | route steps flagged |",
        "|---|---|---|---|---|---|",
    ]
    for variant, v in figures["variants"].items():
        found = sorted(_flagged(v["kidnaps"]))
        when = f"{statistics.median(found):g} / {found[-1]:g} s" if found else "-"
        episodes = sum(r["episodes"] for r in v["routes"])
        share = sum(r["flagged_share"] for r in v["routes"]) / max(len(v["routes"]), 1)
        before = len(v["kidnaps"]) - _measured(v["kidnaps"])
        jumps = sum(1 for k in v["kidnaps"] if k.get("relocalised"))
        lines.append(
            f"| {variant} | {before} of {len(v['kidnaps'])} | "
            f"{len(found)}/{_measured(v['kidnaps'])} ({jumps} by a relocalisation) | {when} | "
            f"{episodes} on {len(v['routes'])} routes | {100 * share:.2f} % |"
        )
    return {"kidnaps": "\n".join(lines)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    v = figures["variants"][VARIANTS[0]]
    found, total = len(_flagged(v["kidnaps"])), _measured(v["kidnaps"])
    episodes = sum(r["episodes"] for r in v["routes"])
    return [
        (
            "a kidnapped robot is flagged lost (localisation_diverged)",
            f"{found}/{total} kidnaps; {episodes} false episodes on {len(v['routes'])} routes",
            "-",
        )
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument("--smoke", action="store_true", help="one tiny case")
    args = parser.parse_args(argv)
    figures = run(smoke=args.smoke)
    print(json.dumps(figures, indent=2) if args.json else tables(figures)["kidnaps"])
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
