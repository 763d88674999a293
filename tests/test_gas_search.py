"""The compass search's plan (eva_missions.perception.gas_search) on fields it can read
exactly; the search on the simulator's filament plume is in tests/test_skill_gas_search.py
and benchmarks/gas.py."""

from __future__ import annotations

import math

import pytest

from eva_missions.perception.gas_search import SourceSearch


def plume(x: float, y: float) -> float:
    """A steady plume from (0, 0) carried along +x: highest at the source, falling off
    downwind and across, nothing upwind."""
    if x < -0.05:
        return 0.0
    width = 0.15 + 0.3 * max(x, 0.0)
    return 100.0 / (1.0 + max(x, 0.0)) * math.exp(-0.5 * (y / width) ** 2)


def run(search: SourceSearch, field, blocked=lambda p: False) -> list[tuple[float, float]]:
    visited = []
    while not search.done:
        p = search.next_point()
        visited.append(p)
        if blocked(p):
            search.skipped(p)
        else:
            search.measured(p, field(*p), samples=10)
    return visited


def test_the_search_climbs_a_plume_from_downwind_to_its_source() -> None:
    search = SourceSearch((2.2, 0.3), max_rounds=20)
    run(search, plume)
    assert math.dist(search.estimate, (0.0, 0.0)) <= 0.25, search.estimate
    assert search.radius < search.min_radius  # it ended by shrinking, not by running out


def test_the_ring_shrinks_only_when_the_centre_is_best() -> None:
    search = SourceSearch((0.0, 0.0), radius=0.8, shrink=0.5, min_radius=0.1, max_rounds=3)
    visited = run(search, plume)
    assert search.rounds == 3 and search.estimate == (0.0, 0.0)
    assert search.radius == pytest.approx(0.1)
    # round 1: the centre and 8 ring points; then 8 new ring points a round, the centre known
    assert len(visited) == 9 + 8 + 8
    assert len(set(visited)) == len(visited)  # nothing measured twice


def test_unreachable_places_are_skipped_and_recorded() -> None:
    def wall(p: tuple[float, float]) -> bool:
        return p[1] > 0.5

    search = SourceSearch((1.5, 0.0), max_rounds=20)
    visited = run(search, plume, blocked=wall)
    assert all(not wall(p) or m.level is None for p, m in zip(visited, search.history, strict=True))
    assert math.dist(search.estimate, (0.0, 0.0)) <= 0.25
    assert any(m.level is None for m in search.history)
    record = search.history[0].to_record()
    assert set(record) == {"x", "y", "level", "samples"}


def test_an_unreachable_start_is_left_and_the_search_ends_as_near_as_it_can_stand() -> None:
    """A source against a wall (x < 0.15 m cannot be stood on): the survey's estimate
    there is left, and the search ends at a reachable place beside the source."""

    def cone(x: float, y: float) -> float:
        return max(0.0, 100.0 * (2.0 - math.hypot(x, y)) / 2.0)

    search = SourceSearch((0.1, 0.0), max_rounds=20)
    run(search, cone, blocked=lambda p: p[0] < 0.15)
    assert search.history[0].level is None  # the start itself was skipped
    assert search.estimate[0] >= 0.15 and math.dist(search.estimate, (0.0, 0.0)) <= 0.35


def test_nothing_reachable_ends_the_search_where_it_started() -> None:
    search = SourceSearch((1.0, 1.0))
    run(search, plume, blocked=lambda p: True)
    assert search.done and search.rounds == 1 and search.estimate == (1.0, 1.0)


def test_the_plan_must_be_followed_and_parameters_make_sense() -> None:
    search = SourceSearch((0.0, 0.0))
    with pytest.raises(RuntimeError):
        search.measured((5.0, 5.0), 1.0)
    for bad in ({"radius": 0.0}, {"shrink": 1.0}, {"min_radius": -1.0}, {"points": 2}):
        with pytest.raises(ValueError):
            SourceSearch((0.0, 0.0), **bad)
