"""A fleet's alarm response on a large platform: from a mounted detector's alarm to the
first independent gas sample, anywhere on a 50 m x 30 m deck patrolled by three robots
(target: at most 60 s of simulated time).

The deck is a generated map (0.05 m cells): a hall crowded with a grid of equipment
blocks (2 m x 1.5 m, aisles of 2 m and 3 m).
Three robots patrol its thirds, each a loop of four checkpoints (``eva watch
missions/patrol.yaml missions/gas_alarm_response.yaml --robots alpha,bravo,charlie
--reconnect-s 10``, the fleet simulator embedded, free-running). Each trial puts one leak
with a detector beside it at a seeded random free place of the deck; the detector alarms
about 5 s into the run, while the robots are somewhere on their loops. ``watch.json``
gives the robot chosen, its planned ETA and ``response_time_s`` (alarm raised to the
response mission's ``gas_first_sample``).
"""

from __future__ import annotations

import argparse
import json
import random
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from eva_missions.transport.session import free_loopback_endpoint  # noqa: E402

METHOD = "one eva watch run per trial (seeded leak positions)"
TARGET_S = 60.0
WIDTH_M, HEIGHT_M, RES = 50.0, 30.0, 0.05
SPEED = "4"
# Seconds a robot's backend may stop answering before the fleet gives it up (as the soak
# runs a day): on a loaded machine one state call of the three-robot simulator can miss
# its 1.4 s budget, and without a grace that robot is lost for the rest of the trial.
RECONNECT_S = "10"
ROBOTS = {
    "alpha": ([2.0, 15.0], [[2.0, 6.0], [14.0, 6.0], [14.0, 24.0], [2.0, 24.0]]),
    "bravo": ([18.0, 15.0], [[18.0, 6.0], [30.0, 6.0], [30.0, 24.0], [18.0, 24.0]]),
    "charlie": ([34.0, 15.0], [[34.0, 6.0], [48.0, 6.0], [48.0, 24.0], [34.0, 24.0]]),
}
# Equipment: a grid of 2 m x 1.5 m blocks with 2 m and 3 m aisles between them, as
# crowded as a process deck (the datasheet LiDAR reaches 3.5 m: in an empty hall of
# this size the robots could not localise).
BLOCKS = [
    (float(x), float(y), 2.0, 1.5)
    for x in np.arange(3.0, 46.0, 4.0)
    for y in np.arange(3.0, 27.1, 4.5)
]


def write_deck(folder: Path) -> None:
    """map.pgm / map.yaml of the deck: walls round it, the equipment blocks inside."""
    rows, cols = int(HEIGHT_M / RES), int(WIDTH_M / RES)
    image = np.full((rows, cols), 254, np.uint8)
    image[:4, :] = image[-4:, :] = 0
    image[:, :4] = image[:, -4:] = 0
    for x, y, w, h in BLOCKS:
        c0, c1 = int(x / RES), int((x + w) / RES)
        r1, r0 = rows - int(y / RES), rows - int((y + h) / RES)
        image[r0:r1, c0:c1] = 0
    cv2.imwrite(str(folder / "map.pgm"), image)
    (folder / "map.yaml").write_text(
        "image: map.pgm\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )


def free_point(rng: random.Random) -> tuple[float, float]:
    """A point of the deck at least 0.7 m from the walls and the equipment."""
    while True:
        x, y = rng.uniform(1.0, WIDTH_M - 1.0), rng.uniform(1.0, HEIGHT_M - 1.0)
        if all(
            not (bx - 0.7 < x < bx + w + 0.7 and by - 0.7 < y < by + h + 0.7)
            for bx, by, w, h in BLOCKS
        ):
            return round(x, 2), round(y, 2)


def world_text(leak: tuple[float, float]) -> str:
    robots = "\n".join(
        f"  - {{name: {name}, start: [{s[0]}, {s[1]}, 0.0]}}" for name, (s, _) in ROBOTS.items()
    )
    detector = (leak[0] + 0.6, leak[1])
    return (
        f"version: 1\nname: deck\nmap: map.yaml\nrobots:\n{robots}\n"
        f"gas_leaks: [{{center: [{leak[0]}, {leak[1]}], spread: 2.0, noise: 0.5}}]\n"
        f"gas_detectors: [{{id: gd-1, position: [{detector[0]}, {detector[1]}]}}]\n"
    )


def run_trial(leak: tuple[float, float], duration: float) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        write_deck(folder)
        (folder / "world.yaml").write_text(world_text(leak))
        report = folder / "report"
        params = [
            arg
            for name, (_, route) in ROBOTS.items()
            for arg in ("--param", f"{name}:route={json.dumps(route)}")
        ]
        cmd = [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "watch",
            "missions/patrol.yaml",
            "missions/gas_alarm_response.yaml",
            "--robots",
            ",".join(ROBOTS),
            "--world",
            str(folder / "world.yaml"),
            "--speed",
            SPEED,
            "--param",
            "laps=-1",
            *params,
            "--duration",
            str(duration),
            "--report",
            str(report),
            "--control",
            free_loopback_endpoint(),
            "--reconnect-s",
            RECONNECT_S,
        ]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900)
        path = report / "watch.json"
        if not path.exists():
            return {"leak": leak, "error": proc.stderr.strip().splitlines()[-1:]}
        record = json.loads(path.read_text())
        truth = json.loads((report / "sim_truth.json").read_text())
    alarm = record["alarms"][0] if record["alarms"] else {}
    chosen = alarm.get("chosen") or {}
    eta = next(
        (c["eta_s"] for c in chosen.get("candidates", []) if c["robot"] == alarm.get("robot")), None
    )
    return {
        "leak": leak,
        "robot": alarm.get("robot"),
        "eta_s": eta,
        "response_s": alarm.get("response_time_s"),
        "outcome": alarm.get("outcome"),
        "robot_collisions": len(truth.get("robot_collisions", [])),
        "lost": [e["robot"] for e in record["events"] if e["type"] == "backend_lost"],
        "alarms_raised": len(record["alarms"]),
    }


def run(smoke: bool = False) -> dict[str, Any]:
    rng = random.Random(12)
    trials, duration = (1, 60.0) if smoke else (6, 150.0)
    results = [run_trial(free_point(rng), duration) for _ in range(trials)]
    times = [r["response_s"] for r in results if r.get("response_s") is not None]
    return {
        "trials": results,
        "deck_m": [WIDTH_M, HEIGHT_M],
        "speed": SPEED,
        "answered": len(times),
        "response_s": {
            "mean": round(statistics.fmean(times), 1) if times else None,
            "max": round(max(times), 1) if times else None,
        },
        "within_target": sum(1 for t in times if t <= TARGET_S),
        "robot_collisions": sum(r.get("robot_collisions", 0) for r in results),
        "robots_lost": sum(len(r.get("lost", [])) for r in results),
    }


def tables(figures: dict[str, Any]) -> dict[str, str]:
    rows = ["| leak at | robot | planned ETA | response | outcome |", "|---|---|---|---|---|"]
    for trial in figures["trials"]:
        leak = trial["leak"]
        rows.append(
            f"| ({leak[0]:.1f}, {leak[1]:.1f}) | {trial.get('robot') or '-'} | "
            f"{trial.get('eta_s') or '-'} s | {trial.get('response_s') or '-'} s | "
            f"{trial.get('outcome') or trial.get('error') or '-'} |"
        )
    response = figures["response_s"]
    rows.append("")
    rows.append(
        f"Answered {figures['answered']} of {len(figures['trials'])}; response mean "
        f"{response['mean']} s, max {response['max']} s; "
        f"{figures['within_target']} within {TARGET_S:g} s; collisions between "
        f"robots: {figures['robot_collisions']}; robots lost: {figures['robots_lost']}."
    )
    return {"trials": "\n".join(rows)}


def summary(figures: dict[str, Any]) -> list[tuple[str, str, str]]:
    worst = figures["response_s"]["max"]
    met = worst is not None and worst <= TARGET_S and figures["answered"] == len(figures["trials"])
    return [
        (
            "Fleet: alarm to first sample <= 60 s anywhere on 50 m x 30 m, three robots",
            f"max {worst} s, mean {figures['response_s']['mean']} s over "
            f"{len(figures['trials'])} leaks",
            "yes" if met else "no",
        )
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="one short trial")
    args = parser.parse_args()
    print(json.dumps(run(args.smoke), indent=1))


if __name__ == "__main__":
    main()
