"""Smoke tests of the benchmarks and of ``python -m benchmarks``: each script runs its
public functions on one tiny case, so the scripts cannot rot unnoticed, and the doc's
generated tables must match the stored results (benchmarks/results/*.json); the full runs
and their numbers are in docs/benchmarks.md."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # benchmarks/ is a folder of scripts, not an installed package

from benchmarks import gas, harness, perception  # noqa: E402

SHORT_ROUTE = [(1.0, -2.3)]


def test_layouts_are_seeded_and_respect_their_constraints() -> None:
    _, room = perception.load_room()
    a, b = perception.make_layout(3), perception.make_layout(3)
    assert a.record() == b.record()  # the seed fixes the layout
    assert len(a.obstacles) == 3 and a.roles[:2] == ["wall", "pair"]
    assert perception.MIN_WALL_GAP <= a.wall_gaps[0] <= perception.NEAR_WALL_GAP
    low, high = perception.PAIR_GAP
    assert low <= perception.pair_gap(a.obstacles[0], a.obstacles[1]) <= high
    assert perception.route_reachable(room, a.obstacles)
    assert perception.make_layout(0).obstacles == []


def test_match_is_one_to_one_within_the_gate() -> None:
    truth = np.array([[0.0, 0.0], [1.0, 0.0]])
    found = np.array([[0.05, 0.0], [0.1, 0.0], [3.0, 3.0]])
    pairs = perception.match(truth, found)
    assert [(t, f) for t, f, _ in pairs] == [(0, 0)]  # (1, 0) is outside the 0.3 m gate
    assert pairs[0][2] == pytest.approx(0.05)


def test_perception_benchmark_one_tiny_layout() -> None:
    # Layout 1: one cylinder near a wall, 0.73 m from the start, in view at the start.
    result = perception.run_layout(1, route=SHORT_ROUTE)
    assert result["statuses"] == ["succeeded"]
    assert result["scans_seeing"][0] > 0
    better = result["methods"]["expected_range"]
    assert better["found"] == 1 and better["false"] == []
    assert better["errors"][0] < 0.1
    assert better["integrate_ms"]["n"] == result["scans"]
    summary = perception.summarise([result])
    assert summary["obstacles"] == 1 and summary["methods"]["expected_range"]["found"] == 1
    table = perception.format_table(summary)
    assert "| obstacles found | " in table and "expected_range" in table


def test_gas_benchmark_one_leak_on_the_filament_plume() -> None:
    # The brief's leak, surveyed from two stops, on the filament plume (the default).
    result = gas.run_leak(0, route=[(-0.5, 2.4), (0.0, 0.0)])
    assert result["model"] == "filament" and result["ir_stops"] == 2
    assert result["readings_with_gas"] > 20  # the stops are downwind: the plume reaches them
    maps = result["maps"]
    assert maps["mean"]["peak"] > 0 and maps["variance"]["peak"] > 0
    summary = gas.summarise([result])
    assert set(summary) == {"leaks", *gas.METHODS}
    made = gas.tables({"leaks": [result], "summary": summary, "target_m": gas.TARGET_M})
    assert "variance map" in made["leaks"] and "Kernel DM+V" in made["summary"]


def test_gas_benchmark_cone_leak_is_located_by_the_cone_fit() -> None:
    # The brief's cone, for comparison: the estimator's own model, found from two stops.
    result = gas.run_leak(0, route=[(-0.5, 2.4), (0.0, 0.0)], model="cone")
    assert result["cone"] is not None and result["cone"]["error"] < gas.TARGET_M


def _bench(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "benchmarks", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_every_script_plugs_into_the_harness() -> None:
    names = harness.discover()
    for name in ("executive", "gas", "language", "navigation", "perception", "transport"):
        assert name in names
    assert "harness" not in names
    listed = _bench("--list")
    assert listed.returncode == 0 and listed.stdout.split() == names


def test_the_doc_matches_the_stored_results() -> None:
    # A figure edited by hand, or a result rerun without regenerating the doc, fails here.
    checked = _bench("--check")
    assert checked.returncode == 0, checked.stderr
    text = harness.DOC.read_text()
    assert harness.BLOCK.search(text), "docs/benchmarks.md has no generated tables"
    assert not harness.smoke_results(harness.read_results())


def test_a_hand_edited_figure_is_stale(tmp_path: Path) -> None:
    records = {"language": _language_record(compile_ms=48.04)}
    doc = "# B\n\n<!-- bench:language/language -->\n<!-- /bench -->\n"
    doc += "Compile <!-- v:language:compile_ms:.1f -->x<!-- /v --> ms.\n"
    rendered = harness.render(doc, records)
    assert (
        "| 48.0 ms (median of 15" in rendered
        and "Compile <!-- v:language:compile_ms:.1f -->48.0<" in rendered
    )
    assert harness.stale_regions(rendered, records) == []
    edited = rendered.replace("| 48.0 ms (median", "| 41.0 ms (median")
    assert harness.stale_regions(edited, records) == ["bench:language/language"]
    with pytest.raises(harness.BenchError, match="no result for benchmark 'gas'"):
        harness.render("<!-- bench:gas/summary -->\n<!-- /bench -->\n", records)


def _language_record(compile_ms: float) -> dict:
    figures = {
        "compile_ms": compile_ms, "compile_ms_repeats": [47.9, compile_ms, 48.3],
        "compile_without_yaml_ms": 16.0, "compile_nodes": 1051, "tick_tree": [50, 20],
        "compile_runs": 15, "compile_target_ms": 50.0, "compiled_tick_ms": 14.8,
        "stock_tick_ms": 15.8, "ratio": 0.94, "ratio_target": 1.2,
    }  # fmt: skip
    return {
        "benchmark": "language", "date": "2026-12-14 21:00 UTC", "machine": "test",
        "load": [1.0, 1.0], "smoke": False, "method": "test", "wall_s": 1.0, "figures": figures,
    }  # fmt: skip


def test_smoke_runs_write_json_and_leave_the_doc_alone(tmp_path: Path) -> None:
    before = harness.DOC.read_text()
    ran = _bench("language", "executive", "navigation", "--smoke", "--out", str(tmp_path))
    assert ran.returncode == 0, ran.stderr
    for name in ("language", "executive", "navigation"):
        record = json.loads((tmp_path / f"{name}.json").read_text())
        assert record["smoke"] is True and record["figures"]
        assert harness.load(name).tables(record["figures"])
    executive = json.loads((tmp_path / "executive.json").read_text())["figures"]
    busy = max(executive["cases"], key=lambda c: c["changing"])
    assert busy["events_per_tick"] >= busy["changing"]  # every change journaled
    assert busy["trees_received"] > 0  # and the tree published to a real subscriber
    assert harness.DOC.read_text() == before


def test_bad_arguments_exit_2_with_one_line() -> None:
    for args in (["nosuch"], ["--timeout", "0"]):
        result = _bench(*args)
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert len(result.stderr.strip().splitlines()) <= 2


def test_ros1_bridge_benchmark_smoke() -> None:
    from benchmarks import ros1_bridge

    figures = ros1_bridge.run(smoke=True)  # a real rosmaster, eva ros1-sim and the bridge
    for side in ("direct", "bridge"):
        assert figures[side]["goals"] == 5
        assert 0 < figures[side]["accept"]["median_ms"] <= figures[side]["result"]["median_ms"]
    assert "through the ROS 1 bridge" in ros1_bridge.tables(figures)["round_trips"]
    assert ros1_bridge.summary(figures)[0][2] in ("yes", "no")


def test_soak_benchmark_smoke() -> None:
    from benchmarks import soak

    # 2 simulated hours: a round, the leak's confirmed alarm, spike alarms, two lockdowns,
    # a SIGKILL and restart of eva watch, then the idle CPU measurement
    figures = soak.run(smoke=True)
    assert figures["rounds_due"] >= 1 and not figures["unaccounted"] and not figures["unexplained"]
    assert figures["lockdowns"] == 2 and figures["restarts"] == 1
    assert figures["stuck"] == [] and figures["events_lost"] == 0
    answered, cut_off = figures["alarms_answered"], figures["alarms_interrupted"]
    assert answered + cut_off == figures["alarms_raised"] and answered >= 1 and cut_off <= 1
    assert all(s <= 180 for s in figures["dock_after_lockdown_s"])
    assert "journal events lost" in soak.tables(figures)["day"]


def test_fleet_alarms_benchmark_smoke() -> None:
    from benchmarks import fleet_alarms

    # 50 detectors through a real router; every stepped detector alarms, none is lost
    figures = fleet_alarms.run(smoke=True)
    assert figures["received"] == figures["published"] > 0
    assert figures["alarms"] == figures["alarms_expected"] > 0
    assert 0 < figures["latency_ms"]["p50"] <= figures["latency_ms"]["max"]
    assert "alarms raised / expected" in fleet_alarms.tables(figures)["latency"]
    assert fleet_alarms.summary(figures)[0][2] in ("yes", "no")


def test_fleet_response_benchmark_smoke() -> None:
    from benchmarks import fleet_response

    figures = fleet_response.run(smoke=True)  # one trial on the generated deck
    (trial,) = figures["trials"]
    assert trial.get("lost") == [] and trial.get("alarms_raised") == 1, trial
    assert trial.get("robot") in fleet_response.ROBOTS, trial
    assert figures["robot_collisions"] == 0
    assert "planned ETA" in fleet_response.tables(figures)["trials"]


def test_fleet_sim_benchmark_smoke() -> None:
    from benchmarks import fleet_sim

    figures = fleet_sim.run(smoke=True)  # 5 sim s of three robots, and of alpha alone
    three, one = figures["three"], figures["one"]
    assert three["robots"] == 3 and one["robots"] == 1
    assert three["sim_time_s"] == one["sim_time_s"] == 5.0
    assert three["real_time_factor"] > 0 and three["distance_m"] > 0.5
    assert three["robot_collisions"] == 0 and figures["served"]["sim_time_s"] > 0
    assert abs(sum(figures["profile"]["shares"].values()) - 1.0) < 0.01
    assert "three robots" in fleet_sim.tables(figures)["rtf"]
    assert fleet_sim.summary(figures)[0][2] in ("yes", "no", "per CPU second only")


def test_localisation_benchmark_smoke() -> None:
    from benchmarks import localisation

    figures = localisation.run(smoke=True)  # one kidnap at 0.3 s, one leg of the route
    for variant in localisation.VARIANTS:
        v = figures["variants"][variant]
        (kidnap,) = v["kidnaps"]
        assert not kidnap["lost_before"], kidnap
        (leg,) = v["routes"]
        assert leg["reached"] == "1/1" and leg["episodes"] == 0, leg
    # Within the smoke's 5 s only the wall test catches it (the fit test is still in
    # its grace after the initialisation).
    (kidnap,) = figures["variants"][localisation.VARIANTS[0]]["kidnaps"]
    assert kidnap["flagged_after_s"] is not None, kidnap
    table = localisation.tables(figures)["kidnaps"]
    assert "| beams through walls | 0 of 1 | 1/1 (0 by a relocalisation) |" in table, table
    assert localisation.summary(figures)[0][1].startswith("1/1 kidnaps")


def test_tick_anatomy_benchmark_smoke() -> None:
    from benchmarks import tick_anatomy

    figures = tick_anatomy.run(smoke=True)  # the goto mission, both processes timed
    (run,) = figures["runs"]
    assert run["ticks"] > 100 and run["mean_ms"]["simulation"] > 0 and run["mean_ms"]["link"] > 0
    # The parts account for the loop's wall time per tick, which the report measures apart
    # (the loop also holds the time before the first step and after the last).
    parts = tick_anatomy.parts_ms(run)
    assert 0.5 * run["loop_ms_per_tick"] <= parts <= 1.1 * run["loop_ms_per_tick"], run
    assert "link and hand-offs" in tick_anatomy.tables(figures)["ticks"]
    assert tick_anatomy.summary(figures)[0][2] == "-"
