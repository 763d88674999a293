"""gas_search end to end: missions/gas_locate.yaml on the simulator's filament plume (the
estimators do not know that model), through eva run and the real protocol."""

from __future__ import annotations

import json
import math
from pathlib import Path

WORLD = Path(__file__).resolve().parents[1] / "worlds" / "vg12_plume" / "world.yaml"
LEAK = (1.944, -1.676)  # the world's leak: its survey map places it downwind, outside 0.5 m


def test_the_search_finds_the_leak_the_survey_map_misplaced(tmp_path: Path, eva_run) -> None:
    report = tmp_path / "report"
    run = eva_run("missions/gas_locate.yaml", "--world", str(WORLD), report=report, speed="max")
    returncode, stderr = run.finish(400)
    assert returncode == 0, stderr[-2000:]
    gas = json.loads((report / "report.json").read_text())["gas"]
    survey, search = gas["map"]["source"], gas["search"]
    survey_error = math.dist((survey["x"], survey["y"]), LEAK)
    search_error = math.dist((search["x"], search["y"]), LEAK)
    assert search_error <= 0.5, (search_error, survey_error, search)
    assert survey_error > 0.5  # what the search is for: the map alone misses the target
    assert search["method"] == "search" and search["rounds"] >= 2
    measured = [m for m in search["measurements"] if m["level"] is not None]
    assert len(measured) >= 9 and all(m["samples"] >= 5 for m in measured)
    # the answer is the place with the highest mean reading of the last ring
    best = max(measured[-8:], key=lambda m: m["level"])
    assert best["level"] > 0 and math.dist((best["x"], best["y"]), LEAK) <= 1.0
    assert '"type": "gas_search"' in run.journal_text()


def test_without_a_start_or_a_survey_source_it_fails_no_start(tmp_path: Path, eva_run) -> None:
    mission = tmp_path / "search.yaml"
    mission.write_text("mission: search_only\nroot:\n  gas_search: {}\n")
    report = tmp_path / "report"
    run = eva_run(str(mission), report=report, speed="max")
    returncode, _ = run.finish(120)
    assert returncode == 1
    result = json.loads((report / "report.json").read_text())
    assert result["reason"] == "no_start"
