"""Ray-casting throughput on the vg12 map: the vectorised LiDAR caster against a plain
per-beam Python loop (Amanatides-Woo grid traversal plus analytic obstacle tests).

Both cast the same 360-beam scans (range 3.5 m) from the same poses among the same
world obstacles (the brief's boxes and cylinder, a chair leg, a low object the LiDAR
cannot see), and the script checks that they agree. Times are the best of several
repeats of process CPU time, to be fair on a loaded machine, the vectorised casts taken
in turn so that their figures come from the same moments.

    python benchmarks/raycast.py [--poses 200] [--repeats 15] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ROUTE = [(1.0, -2.3), (2.75, -0.8), (0.0, 0.0), (3.5, 0.25), (4.0, -2.35), (4.8, -1.0), (-0.5, 2.4)]


def world():
    """The vg12 map, a Lidar on it with the experiments' obstacles, and that map."""
    if str(ROOT) not in sys.path:
        sys.path.insert(0, str(ROOT))  # run as a plain script from anywhere
    from eva_missions.gridmap import GridMap
    from sim_backend.geometry import Obstacle
    from sim_backend.lidar import Lidar, LidarConfig

    static = GridMap.load(ROOT / "worlds" / "vg12" / "map.yaml")
    obstacles = [
        Obstacle("box", (2.0, -1.6), size=(0.31, 0.40), yaw=0.4),
        Obstacle("box", (3.9, -0.3), size=(0.19, 0.25)),
        Obstacle("cylinder", (1.0, 1.2), radius=0.10),
        Obstacle("cylinder", (0.6, -0.9), radius=0.01),  # chair leg
        Obstacle("cylinder", (3.0, 0.6), radius=0.0275, height=0.115),  # below the LiDAR
    ]
    lidar = Lidar(static, obstacles, LidarConfig(noise_std=0.0, range_resolution=0.0))
    return static, lidar


def sample_poses(static, n: int, seed: int = 0) -> np.ndarray:
    """Route checkpoints first, then random poses in free cells of the known area."""
    rng = np.random.default_rng(seed)
    iy, ix = np.nonzero(static.free)
    pick = rng.choice(ix.size, max(n - len(ROUTE), 0))
    x, y = static.cell_to_world(ix[pick], iy[pick])
    poses = np.column_stack(
        [
            np.r_[[p[0] for p in ROUTE], x],
            np.r_[[p[1] for p in ROUTE], y],
            rng.uniform(-math.pi, math.pi, len(ROUTE) + pick.size),
        ]
    )
    return poses[:n]


# --------------------------------------------------------------------------- loop baseline


def loop_scan(static, lidar, pose) -> list[float]:
    """One scan, one beam at a time, in plain Python (the baseline)."""
    solid = (static.grid != 0).tolist()
    return [
        min(
            _loop_grid(solid, static, pose[0], pose[1], pose[2] + a, lidar.config.range_max),
            *(_loop_obstacle(ob, pose[0], pose[1], pose[2] + a) for ob in lidar.obstacles),
        )
        for a in lidar.angles.tolist()
    ]


def _loop_grid(solid, static, x, y, angle, max_range) -> float:
    res, (ox, oy) = static.resolution, static.origin
    w, h = static.width, static.height
    gx, gy = (x - ox) / res, (y - oy) / res
    ix, iy = math.floor(gx), math.floor(gy)
    if not (0 <= ix < w and 0 <= iy < h) or solid[iy][ix]:
        return 0.0
    dx, dy = math.cos(angle), math.sin(angle)
    step_x, step_y = (1 if dx >= 0 else -1), (1 if dy >= 0 else -1)
    t_dx = res / abs(dx) if dx else math.inf
    t_dy = res / abs(dy) if dy else math.inf
    t_x = ((ix + (step_x > 0)) - gx) / dx * res if dx else math.inf
    t_y = ((iy + (step_y > 0)) - gy) / dy * res if dy else math.inf
    while True:
        if t_x < t_y:
            t, ix, t_x = t_x, ix + step_x, t_x + t_dx
        else:
            t, iy, t_y = t_y, iy + step_y, t_y + t_dy
        if t > max_range:
            return math.inf
        if not (0 <= ix < w and 0 <= iy < h) or solid[iy][ix]:
            return t


def _loop_obstacle(ob, x, y, angle) -> float:
    dx, dy = math.cos(angle), math.sin(angle)
    px, py = x - ob.center[0], y - ob.center[1]
    if ob.shape == "cylinder":
        b = px * dx + py * dy
        disc = b * b - (px * px + py * py - ob.radius**2)
        if disc < 0 or -b + math.sqrt(disc) < 0:
            return math.inf
        return max(-b - math.sqrt(disc), 0.0)
    c, s = math.cos(ob.yaw), math.sin(ob.yaw)
    lo = (c * px + s * py, -s * px + c * py)
    ld = (c * dx + s * dy, -s * dx + c * dy)
    near, far = -math.inf, math.inf
    for o, d, half in zip(lo, ld, (ob.size[0] / 2, ob.size[1] / 2), strict=True):
        if abs(d) < 1e-12:
            if abs(o) > half:
                return math.inf
            continue
        t1, t2 = (-half - o) / d, (half - o) / d
        near, far = max(near, min(t1, t2)), min(far, max(t1, t2))
    return max(near, 0.0) if near <= far and far >= 0 else math.inf


# --------------------------------------------------------------------------- timing


def best_time(fn, repeats: int) -> float:
    """Best CPU time of this process over ``repeats`` runs of ``fn`` (seconds). CPU time
    rather than wall time, so that other load on a shared machine counts less."""
    return best_times([fn], repeats)[0]


def best_times(fns, repeats: int) -> list[float]:
    """:func:`best_time` of each of ``fns``, their runs taken in turn (one of each per
    repeat): the machine's speed drifts over seconds here, and figures compared with
    each other should come from the same moments."""
    best = [math.inf] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            start = time.process_time()
            fn()
            best[i] = min(best[i], time.process_time() - start)
    return best


def measure(n_poses: int, repeats: int, loop_poses: int) -> dict:
    static, lidar = world()
    poses = sample_poses(static, n_poses)
    beams = lidar.config.beams
    lidar.true_ranges(poses[0])  # warm up

    def scans() -> None:
        for pose in poses:
            lidar.true_ranges(pose)

    walls = type(lidar)(static, [], lidar.config)  # the grid caster alone

    def wall_scans() -> None:
        for pose in poses:
            walls.true_ranges(pose)

    def batch() -> None:
        lidar.cast(poses[:, 0], poses[:, 1], poses[:, 2])

    t_scan, t_batch, t_walls = best_times([scans, batch, wall_scans], repeats)
    few = poses[:loop_poses]
    loop_ranges: list[list[float]] = []
    t_loop = best_time(
        lambda: loop_ranges.__setitem__(slice(None), [loop_scan(static, lidar, p) for p in few]),
        max(1, repeats // 2),
    )
    ref = np.array(loop_ranges)
    cfg = lidar.config
    ref = np.where((ref >= cfg.range_min) & (ref <= cfg.range_max), ref, np.inf).astype(np.float32)
    vec = np.array([lidar.true_ranges(p) for p in few])
    both = np.isfinite(ref) & np.isfinite(vec)
    scan_rate = n_poses * beams / t_scan
    loop_rate = len(few) * beams / t_loop
    return {
        "map": "worlds/vg12/map.yaml",
        "beams": beams,
        "range_max_m": lidar.config.range_max,
        "obstacles": len(lidar.obstacles),
        "poses": n_poses,
        "repeats": repeats,
        "vectorised_scan_rays_per_s": scan_rate,
        "vectorised_batch_rays_per_s": n_poses * beams / t_batch,
        "vectorised_scan_walls_only_rays_per_s": n_poses * beams / t_walls,
        "loop_rays_per_s": loop_rate,
        "loop_poses": len(few),
        "speedup_scan_vs_loop": scan_rate / loop_rate,
        "max_abs_diff_m": float(np.abs(ref[both] - vec[both]).max()) if both.any() else 0.0,
        "inf_mismatches": int((np.isfinite(ref) != np.isfinite(vec)).sum()),
    }


METHOD = "best of 15 repeats of process CPU time, the three vectorised casts taken in turn"
TARGET_RAYS_PER_S = 1e6
REPEATS = 15  # the speed here drifts over seconds: many short repeats find its best


def run(smoke: bool = False) -> dict:
    """The default measurement (smoke: 10 poses, one repeat)."""
    return measure(10, 1, 2) if smoke else measure(200, REPEATS, 10)


def tables(figures: dict) -> dict[str, str]:
    f = figures
    rows = [
        ("vectorised, one scan per call", f"{f['vectorised_scan_rays_per_s']:,.0f}"),
        (f"vectorised, {f['poses']} poses per call", f"{f['vectorised_batch_rays_per_s']:,.0f}"),
        ("vectorised, walls only, one scan", f"{f['vectorised_scan_walls_only_rays_per_s']:,.0f}"),
        ("plain per-beam Python loop", f"{f['loop_rays_per_s']:,.0f}"),
        ("speed-up, one scan per call", f"{f['speedup_scan_vs_loop']:.1f}x"),
    ]
    lines = ["| caster | rays/s |", "|---|---|"] + [f"| {a} | {b} |" for a, b in rows]
    lines += [
        "",
        f"vg12, {f['beams']} beams to {f['range_max_m']} m, {f['obstacles']} obstacles above "
        f"the LiDAR plane. Agreement of the two casters: max difference "
        f"{f['max_abs_diff_m']:.2g} m, {f['inf_mismatches']} hit/no-hit mismatches.",
    ]
    return {"raycast": "\n".join(lines)}


def summary(figures: dict) -> list[tuple[str, str, str]]:
    f = figures
    scan, walls = f["vectorised_scan_rays_per_s"], f["vectorised_scan_walls_only_rays_per_s"]
    return [
        (
            "ray casting >= 1 M rays/s (3)",
            f"{scan / 1e6:.2f} M one scan with {f['obstacles']} obstacles; {walls / 1e6:.2f} M "
            f"walls only; {f['vectorised_batch_rays_per_s'] / 1e6:.2f} M batched",
            "yes" if scan >= TARGET_RAYS_PER_S else "no, for one scan with obstacles",
        )
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=200, help="scans for the vectorised caster")
    parser.add_argument("--loop-poses", type=int, default=10, help="scans for the Python loop")
    parser.add_argument("--repeats", type=int, default=REPEATS, help="best of this many repeats")
    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    args = parser.parse_args(argv)
    result = measure(args.poses, args.repeats, min(args.loop_poses, args.poses))
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(
        f"vg12, {result['beams']} beams to {result['range_max_m']} m, "
        f"{result['obstacles']} obstacles above the LiDAR plane"
    )
    print(f"vectorised, one scan per call : {result['vectorised_scan_rays_per_s']:>12,.0f} rays/s")
    print(
        f"vectorised, {result['poses']} poses per call: "
        f"{result['vectorised_batch_rays_per_s']:>10,.0f} rays/s"
    )
    print(
        f"vectorised, walls only, 1 scan: "
        f"{result['vectorised_scan_walls_only_rays_per_s']:>12,.0f} rays/s"
    )
    print(f"per-beam Python loop          : {result['loop_rays_per_s']:>12,.0f} rays/s")
    print(f"speed-up (one scan per call)  : {result['speedup_scan_vs_loop']:>12.1f} x")
    print(
        f"agreement: max |diff| {result['max_abs_diff_m']:.2e} m, "
        f"{result['inf_mismatches']} hit/no-hit mismatches"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
