"""Skills against the real simulator over zenoh: normal cases, failure reasons, halts."""

from __future__ import annotations

import math
from pathlib import Path

from conftest import eva, read_json, write_world


def _mission(tmp_path: Path, root: str, name: str = "m") -> Path:
    path = tmp_path / f"{name}.yaml"
    path.write_text(f"mission: {name}\nroot:\n{root}")
    return path


def _run(tmp_path: Path, mission: Path, world: Path | None = None, *extra: str):
    args = ["run", str(mission), "--report", str(tmp_path / "r"), *extra]
    if world is not None:
        args += ["--world", str(world)]
    result = eva(*args, timeout=300)
    report = read_json(tmp_path / "r" / "report.json")
    return result, report


def _events(report: dict, kind: str) -> list[dict]:
    return [e for e in report["events"] if e["type"] == kind]


def test_follow_route_skips_a_checkpoint_covered_by_a_box(tmp_path: Path) -> None:
    world = write_world(
        tmp_path / "w",
        "map: map.yaml\nobstacles:\n"
        "  - {shape: box, center: [2.75, -0.8], size: [0.5, 0.5], height: 0.4}\n",
    )
    mission = _mission(
        tmp_path,
        "  follow_route:\n    waypoints: [[1.0, -2.3], [2.75, -0.8], [3.5, 0.25]]\n"
        "    waypoint_timeout: 60\n    output: lap\n",
    )
    result, report = _run(tmp_path, mission, world)
    assert result.returncode == 0, result.stderr
    assert [c["point"] for c in report["checkpoints"]["skipped"]] == [[2.75, -0.8]]
    assert report["checkpoints"]["visited"] == [[1.0, -2.3], [3.5, 0.25]]
    skipped = _events(report, "checkpoint_skipped")[0]["detail"]
    # the box covers the goal: once the LiDAR has marked it, no plan reaches it (not the
    # waypoint timeout, which would mean the route waited a minute at the box)
    assert skipped == {"index": 1, "reason": "unreachable"}
    assert read_json(tmp_path / "r" / "sim_truth.json")["collisions"] == 0


def test_follow_route_with_on_unreachable_fail_fails_with_the_reason(tmp_path: Path) -> None:
    mission = _mission(
        tmp_path,
        "  follow_route: {waypoints: [[1.0, -2.3], [40.0, 40.0]], on_unreachable: fail}\n",
    )
    result, report = _run(tmp_path, mission)
    assert result.returncode == 1
    assert report["reason"] == "invalid_goal"
    assert _events(report, "checkpoint_reached")[0]["detail"]["index"] == 0


def test_navigate_timeout_cancels_the_goal_and_names_the_reason(tmp_path: Path) -> None:
    mission = _mission(tmp_path, "  navigate: {goal: [4.8, -1.0], timeout: 5}\n")
    result, report = _run(tmp_path, mission)
    assert result.returncode == 1 and report["reason"] == "timeout"
    failed_at = _events(report, "skill_failure")[0]["t"]
    assert 5.0 <= failed_at <= 5.3  # the skill's own timeout, in sim time
    trajectory = read_json(tmp_path / "r" / "sim_truth.json")["trajectory"]
    moving = [b[0] for a, b in zip(trajectory[:-1], trajectory[1:], strict=True) if _moved(a, b)]
    # the goal still had metres to go: the robot drove until the timeout cancelled it,
    # then stood still within one simulator step and one executive tick
    assert moving and failed_at - 0.25 <= moving[-1] <= failed_at + 0.25
    stopped = _events(report, "robot_stopped")[0]["t"]
    assert failed_at <= stopped <= failed_at + 0.5 and stopped >= moving[-1]
    assert math.dist(trajectory[-1][1:3], (4.8, -1.0)) > 1.0


def _moved(a: list[float], b: list[float], eps: float = 1e-4) -> bool:
    """Whether the true pose changed between two trajectory samples ``[t, x, y, yaw]``."""
    return max(abs(b[1] - a[1]), abs(b[2] - a[2]), abs(b[3] - a[3])) > eps


def _segment(trajectory: list[list[float]], t0: float, t1: float) -> tuple[float, float, float]:
    """Over ``t0 <= t <= t1``: the signed turn (rad), the distance between the ends and
    the displacement along the starting heading (negative: backwards), all true."""
    pts = [p for p in trajectory if t0 <= p[0] <= t1]
    steps = zip(pts[:-1], pts[1:], strict=True)
    turn = sum(math.remainder(b[3] - a[3], math.tau) for a, b in steps)
    (_, x0, y0, yaw0), (_, x1, y1, _) = pts[0], pts[-1]
    along = (x1 - x0) * math.cos(yaw0) + (y1 - y0) * math.sin(yaw0)
    return turn, math.hypot(x1 - x0, y1 - y0), along


def test_gas_check_at_a_pose_averages_fresh_readings(tmp_path: Path) -> None:
    world = write_world(
        tmp_path / "w",
        "map: map.yaml\ngas_leaks: [{center: [1.0, -1.0], spread: 2.0, noise: 0.5}]\n",
    )
    mission = _mission(
        tmp_path,
        "  sequence:\n"
        "    - gas_check: {at: [1.0, -1.5], samples: 8, threshold: 5.0, output: gas}\n"
        '    - check: "gas.above and gas.n == 8"\n',
    )
    result, report = _run(tmp_path, mission, world)
    assert result.returncode == 0, result.stderr
    check = _events(report, "gas_check")[0]["detail"]
    # the brief's model where the robot stood: 100 (2 - d) / 2, noise 0.5
    d = math.dist(read_json(tmp_path / "r" / "sim_truth.json")["final_pose"][:2], (1.0, -1.0))
    assert d < 0.65
    assert abs(check["mean"] - 100.0 * (2.0 - d) / 2.0) < 1.5 and check["n"] == 8
    assert 0.0 < check["std"] < 2.0


def test_gas_check_without_readings_fails_with_no_data(tmp_path: Path) -> None:
    mission = _mission(tmp_path, "  gas_check: {samples: 1000, timeout: 3}\n")
    result, report = _run(tmp_path, mission)
    assert result.returncode == 1 and report["reason"] == "no_data"


def test_recovery_behaviours_run_and_return(tmp_path: Path) -> None:
    mission = _mission(
        tmp_path,
        "  sequence:\n"
        "    - recovery: {kind: spin}\n"
        "    - recovery: {kind: back_up}\n"
        "    - recovery: {kind: auto}\n",
    )
    result, report = _run(tmp_path, mission)
    assert result.returncode == 0, result.stderr
    finished = _events(report, "recovery_done")
    done = [e["detail"]["behaviour"] for e in finished]
    assert done[:2] == ["spin", "back_up"] and {"clear_costmap", "wait"} <= set(done)
    truth = read_json(tmp_path / "r" / "sim_truth.json")
    assert truth["collisions"] == 0
    start = _events(report, "skill_start")[0]["t"]
    spin_end, back_end = finished[0]["t"], finished[1]["t"]
    # spin: a quarter turn in place (the navigator's spin_angle, closed on the estimate)
    turn, moved, _ = _segment(truth["trajectory"], start, spin_end)
    assert abs(turn - math.pi / 2) < 0.15 and moved < 0.02
    # back_up: straight backwards by about its 0.2 m, heading kept
    turn, moved, along = _segment(truth["trajectory"], spin_end, back_end)
    assert abs(turn) < 0.05 and -0.3 < along < -0.15 and moved < abs(along) + 0.01


def test_return_to_dock_drives_there_and_charges(tmp_path: Path) -> None:
    world = write_world(
        tmp_path / "w",
        "map: map.yaml\nrobot: {start: [0.0, 0.0, 0.0], battery: 0.5}\ndock: [-0.5, 2.4, 0.0]\n",
    )
    mission = _mission(tmp_path, "  return_to_dock: {until: 0.52}\n")
    result, report = _run(tmp_path, mission, world)
    assert result.returncode == 0, result.stderr
    # the level reached, to the dock action's float tolerance (1e-6: the charge is summed
    # step by step; a loaded CI run ended at 0.5199995)
    assert _events(report, "charged")[0]["detail"]["battery"] >= 0.52 - 1e-6
    assert math.dist(report["final_pose"][:2], (-0.5, 2.4)) < 0.15


def test_dock_away_from_the_dock_fails_with_not_at_dock(tmp_path: Path) -> None:
    result, report = _run(tmp_path, _mission(tmp_path, "  dock: {}\n"))
    assert result.returncode == 1 and report["reason"] == "not_at_dock"


def test_detect_obstacles_baseline_method_runs_end_to_end(tmp_path: Path) -> None:
    world = write_world(
        tmp_path / "w",
        "map: map.yaml\nobstacles:\n  - {shape: cylinder, center: [2.0, -1.5], radius: 0.15}\n",
    )
    mission = _mission(
        tmp_path,
        "  sequence:\n"
        "    - detect_obstacles: {action: start, method: baseline}\n"
        "    - navigate: {goal: [1.0, -2.3]}\n"
        "    - detect_obstacles: {action: stop, output: found}\n"
        '    - check: "len(found) == 1"\n',
    )
    result, report = _run(tmp_path, mission, world)
    assert result.returncode == 0, result.stderr
    (obstacle,) = report["obstacles"]
    assert math.dist((obstacle["x"], obstacle["y"]), (2.0, -1.5)) < 0.2


def test_halted_gas_check_stops_the_robot(tmp_path: Path, eva_run) -> None:
    mission = _mission(tmp_path, "  sequence:\n    - gas_check: {at: [4.8, -1.0], samples: 5}\n")
    # Real time: at --speed 4 the 0.5 s stop budget below is 0.125 s of wall time for
    # the pause, the cancel and the stop to cross the links (see test_e2e_goto's SIGINT).
    run = eva_run(str(mission), report=tmp_path / "r", speed="1")
    assert run.wait_for("skill_start")
    assert eva("pause", "--connect", run.control).returncode == 0
    assert eva("cancel", "--connect", run.control).returncode == 0
    returncode, stderr = run.finish(60)
    assert returncode == 130, stderr
    report = read_json(tmp_path / "r" / "report.json")
    halted = _events(report, "skill_halted")
    stopped = _events(report, "robot_stopped")
    story = [(e["t"], e["type"], e.get("detail")) for e in report["events"] if e["t"] >= 0.1]
    assert halted and stopped and stopped[0]["t"] - halted[0]["t"] <= 0.5, story


def test_a_guard_that_preempts_a_moving_skill_confirms_the_robot_stopped(
    tmp_path: Path,
) -> None:
    """A halt inside the tree, not only a pause or a cancel, ends in robot_stopped."""
    path = tmp_path / "g.yaml"
    path.write_text(
        "mission: g\nguards:\n"
        "  - when: 'time > 3 and not fired'\n"
        "    do: {sequence: [{set: {fired: true}}, {wait: 2}]}\n"
        "root:\n  sequence:\n    - set: {fired: false}\n"
        "    - navigate: {goal: [1.0, -2.3]}\n"
    )
    result, report = _run(tmp_path, path)
    assert result.returncode == 0, result.stderr
    (halted,) = _events(report, "skill_halted")
    stops = [e for e in _events(report, "robot_stopped") if e["t"] < 5.0]
    assert stops, [(e["t"], e["type"]) for e in report["events"]]
    assert halted["t"] <= stops[0]["t"] <= halted["t"] + 0.5
    assert stops[0]["detail"]["after_s"] <= 0.5
    assert not _events(report, "robot_not_stopped")
