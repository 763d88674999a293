"""Smoke tests of the perception benchmarks (``benchmarks/perception.py``, ``gas.py``):
each runs its public function on one tiny case with a short route, so the scripts cannot
rot unnoticed; the full runs and their numbers are in docs/benchmarks.md."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))  # benchmarks/ is a folder of scripts, not an installed package

from benchmarks import gas, perception  # noqa: E402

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


def test_gas_benchmark_one_leak() -> None:
    # The brief's leak, surveyed from two stops that both see it with the IR camera.
    result = gas.run_leak(0, route=[(-0.5, 2.4), (0.0, 0.0)])
    assert result["ir_stops"] == 2 and result["readings_with_gas"] > 20
    assert result["kernel"] is not None and result["kernel"]["error"] < gas.TARGET_M
    assert result["ir_central"] is not None and result["ir_central"]["error"] < gas.TARGET_M
    summary = gas.summarise([result])
    assert summary["kernel"]["located"] == 1 and math.isfinite(summary["kernel"]["mean"])
    assert "Kernel DM+V" in gas.format_tables({"leaks": [result], "summary": summary})
