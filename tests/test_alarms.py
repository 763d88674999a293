"""Alarm triggers: debounce by hold time or k of n, one alarm per excursion, queue order."""

from __future__ import annotations

import numpy as np
import pytest

from eva_missions.alarms import (
    Alarm,
    AlarmQueue,
    DetectorWatch,
    GasAlarmTrigger,
    TriggerError,
    triggers_of,
)


def _feed(watch: DetectorWatch, levels, start: float = 0.0) -> list[Alarm]:
    alarms = []
    for i, level in enumerate(levels):
        alarms += watch.sample("gd-1", [0.0, 0.0], start + i, float(level))
    return alarms


def test_level_must_be_held_above_the_threshold() -> None:
    watch = DetectorWatch([GasAlarmTrigger(threshold=20.0, hold_s=3.0)])
    assert _feed(watch, [25, 25, 25, 10, 25, 25]) == []  # broken by a dip: no alarm
    alarms = _feed(watch, [0, 25, 25, 25, 25], start=9)  # above from t = 10
    assert len(alarms) == 1 and alarms[0].raised_at == 13.0


def test_one_alarm_per_excursion() -> None:
    watch = DetectorWatch([GasAlarmTrigger(threshold=20.0, hold_s=1.0)])
    assert len(_feed(watch, [30] * 20)) == 1
    assert len(_feed(watch, [0, 30, 30], start=30)) == 1  # re-armed after falling back


def test_k_of_n() -> None:
    watch = DetectorWatch([GasAlarmTrigger(threshold=20.0, k=3, n=5)])
    assert _feed(watch, [25, 0, 25, 0, 0]) == []
    assert len(_feed(watch, [25, 25, 0], start=5)) == 1  # window: 0 25 0 25 25


def test_the_original_noise_case_raises_nothing_in_a_day_of_samples() -> None:
    rng = np.random.default_rng(1)
    watch = DetectorWatch([GasAlarmTrigger(threshold=17.7)])  # default hold
    levels = 17.1 + rng.normal(0.0, 0.5, 86_400)
    assert _feed(watch, levels) == []


def test_patterns_choose_detectors() -> None:
    trigger = GasAlarmTrigger(detectors=("gd-*",))
    assert trigger.matches("gd-7") and not trigger.matches("fire-1")


def test_queue_serves_the_highest_level_and_deduplicates() -> None:
    queue = AlarmQueue()
    low, high = Alarm("a", [0, 0], 25.0, 1.0, 0), Alarm("b", [0, 0], 60.0, 1.2, 0)
    assert queue.push(low) and queue.push(high)
    assert not queue.push(Alarm("a", [0, 0], 99.0, 1.5, 0))  # "a" is already queued
    assert queue.oldest() == 1.0
    assert queue.pop() is high and queue.pop() is low and queue.pop() is None
    assert not queue.push(Alarm("a", [0, 0], 30.0, 2.0, 0))  # still being handled
    queue.done(low)
    assert queue.push(Alarm("a", [0, 0], 30.0, 3.0, 0))


def test_an_alarm_record_starts_open_with_the_assignment_before_the_outcome() -> None:
    alarm = Alarm("gd-2", [1.0, 2.0], 41.23456, 7.5, 0)
    record = alarm.open_record("missions/respond.yaml", robot=None, reassignments=[])
    assert record is alarm.record
    assert list(record) == [
        "detector", "position", "raised_at", "level", "robot", "reassignments",
        "outcome", "measured_level", "response_time_s", "report", "mission",
    ]  # fmt: skip
    assert record["level"] == 41.235 and record["raised_at"] == 7.5
    assert record["outcome"] is None and record["mission"] == "missions/respond.yaml"
    assert list(Alarm("gd-3", [0, 0], 1.0, 0.0, 0).open_record("m.yaml"))[4] == "outcome"


def test_silent_detectors() -> None:
    watch = DetectorWatch([GasAlarmTrigger()])
    watch.sample("gd-1", [0, 0], 1.0, 3.0)
    assert watch.newly_silent(5.0) == []
    assert watch.newly_silent(6.5) == ["gd-1"]
    assert watch.newly_silent(7.0) == []  # reported once


@pytest.mark.parametrize(
    "spec, message",
    [
        ({"gas_alarm": {"threshold": "high"}}, "threshold must be a number"),
        ({"gas_alarm": {"hold": 2}}, "no field 'hold'"),
        ({"gas_alarm": {"k": 3}}, "both k and n"),
        ({"gas_alarm": {"k": 6, "n": 5}}, "1 <= k <= n"),
        ({"fire_alarm": {}}, "unknown trigger 'fire_alarm'"),
        ({"gas_alarm": {"detectors": "gd-1"}}, "must be a list"),
    ],
)
def test_bad_triggers(spec: dict, message: str) -> None:
    with pytest.raises(TriggerError, match=message):
        triggers_of([spec])
