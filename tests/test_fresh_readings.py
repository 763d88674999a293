"""The detector's readings as the gas skills take them from snapshots: each once."""

from __future__ import annotations

from skills.gas_survey import FreshReadings


def test_a_reading_repeated_by_later_snapshots_is_taken_once() -> None:
    fresh = FreshReadings()
    assert fresh.take({"gas": None, "gas_t": None}) is None  # no detector reading yet
    assert fresh.take({"gas": 12.5, "gas_t": 3.0}) == (12.5, 3.0)
    assert fresh.take({"gas": 12.5, "gas_t": 3.0}) is None  # the same reading again
    assert fresh.take({"gas": 0.0, "gas_t": 3.2}) == (0.0, 3.2)  # a new one, even if 0
