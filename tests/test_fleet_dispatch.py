"""The fleet dispatcher's rule (eva_missions/dispatch.py): idle robots first, then the
soonest by planned path; a responding robot is taken only for a higher alarm; and the
fleet's command-line inputs."""

from __future__ import annotations

import pytest

from eva_missions.alarms import Alarm, AlarmQueue
from eva_missions.dispatch import DETOUR_FACTOR, ROBOT_SPEED_M_S, Candidate, choose, may_answer
from eva_missions.fleet import parse_robots, split_params


def _c(
    robot: str,
    state: str,
    length: float | None,
    straight: float = 1.0,
    planned: bool = True,
    handling: float | None = None,
) -> Candidate:
    return Candidate(robot, state, straight, length, planned, handling)


def test_the_soonest_free_robot_answers() -> None:
    choice = choose(
        25.0, [_c("a", "patrolling", 12.0), _c("b", "patrolling", 4.0), _c("c", "patrolling", 9.0)]
    )
    assert choice is not None and choice.robot == "b" and not choice.preempts
    assert "4.0 m by planned path" in choice.why and "the next, c" in choice.why


def test_idle_robots_go_first() -> None:
    choice = choose(25.0, [_c("a", "patrolling", 2.0), _c("b", "idle", 10.0)])
    assert choice is not None and choice.robot == "b"
    assert "idle robots go first" in choice.why


def test_a_robot_whose_planner_finds_no_path_is_not_chosen() -> None:
    choice = choose(25.0, [_c("a", "idle", None, straight=0.5), _c("b", "idle", 20.0)])
    assert choice is not None and choice.robot == "b"


def test_without_a_planner_the_straight_line_is_inflated() -> None:
    blind = _c("a", "idle", None, straight=10.0, planned=False)
    assert blind.reachable and blind.distance_m == pytest.approx(10.0 * DETOUR_FACTOR)
    assert blind.eta_s == pytest.approx(10.0 * DETOUR_FACTOR / ROBOT_SPEED_M_S)
    choice = choose(25.0, [blind, _c("b", "idle", 12.0)])
    assert choice is not None and choice.robot == "b"  # 12 m planned beats ~15 m guessed


def test_a_responding_robot_is_taken_only_for_a_higher_alarm() -> None:
    busy = [_c("a", "responding", 3.0, handling=22.0), _c("b", "responding", 1.0, handling=30.0)]
    assert choose(21.0, busy) is None  # lower than both: it waits
    choice = choose(25.0, busy)
    assert choice is not None and choice.robot == "a" and choice.preempts
    assert "lower level" in choice.why


@pytest.mark.parametrize("level", [21.0, 22.0, 25.0, 31.0])
def test_no_robot_may_answer_exactly_when_choose_finds_none(level: float) -> None:
    """The fleet skips planning while no robot may answer: that must never skip a robot
    that choose would have taken (whatever the plans would have said)."""
    for states in (
        [("responding", 22.0), ("responding", 30.0)],
        [("responding", 22.0), ("patrolling", None)],
        [("idle", None)],
        [("responding", None)],
        [("taken_over", None), ("responding", 30.0)],
        [("paused", None), ("responding", 30.0)],
        [("taken_over", None)],
    ):
        candidates = [_c(f"r{i}", st, 3.0, handling=h) for i, (st, h) in enumerate(states)]
        unplanned = [
            _c(c.robot, c.state, None, planned=False, handling=c.handling_level) for c in candidates
        ]
        may = any(may_answer(level, st, h) for st, h in states)
        assert (
            may == (choose(level, candidates) is not None) == (choose(level, unplanned) is not None)
        )
        assert not may or choose(level, candidates) is not None


def test_the_record_lists_every_candidate() -> None:
    choice = choose(25.0, [_c("a", "idle", 5.0), _c("b", "patrolling", None)])
    assert choice is not None
    record = choice.record()
    assert [c["robot"] for c in record["candidates"]] == ["a", "b"]
    assert record["candidates"][1]["reachable"] is False
    assert record["candidates"][0]["eta_s"] == pytest.approx(5.0 / ROBOT_SPEED_M_S, abs=0.1)


def test_requeued_alarms_come_back_first_of_their_level() -> None:
    alarms = AlarmQueue()
    first = Alarm("gd-1", [0, 0], 25.0, 0.0, 0)
    second = Alarm("gd-2", [1, 1], 25.0, 1.0, 0)
    assert alarms.push(first) and alarms.push(second)
    taken = alarms.pop()
    assert taken is first
    assert not alarms.push(first)  # still busy: a detector alarms once at a time
    alarms.requeue(first, urgent=True)
    assert alarms.pop() is first and alarms.pop() is second


def test_robot_names_and_per_robot_params() -> None:
    assert parse_robots("a,b,c") == ["a", "b", "c"]
    with pytest.raises(ValueError, match="named twice"):
        parse_robots("a,b,a")
    with pytest.raises(ValueError):
        parse_robots("a,,b")
    own = split_params({"laps": 2, "b:laps": 5, "c:route": [[0, 0]]}, ["a", "b", "c"])
    assert own == {"a": {"laps": 2}, "b": {"laps": 5}, "c": {"laps": 2, "route": [[0, 0]]}}
    with pytest.raises(ValueError, match="'z' is not one of --robots a,b"):
        split_params({"z:laps": 1}, ["a", "b"])


def test_when_no_planner_finds_a_way_the_nearest_in_a_straight_line_goes() -> None:
    choice = choose(
        25.0, [_c("a", "patrolling", None, straight=6.0), _c("b", "patrolling", None, straight=2.0)]
    )
    assert choice is not None and choice.robot == "b"
    assert "no robot's planner found a path" in choice.why


def test_a_robot_taken_over_is_never_sent() -> None:
    # nearest and idle otherwise, but an operator drives it
    assert choose(25.0, [_c("a", "taken_over", 1.0)]) is None
    assert not may_answer(25.0, "taken_over", None)
    choice = choose(25.0, [_c("a", "taken_over", 1.0), _c("b", "patrolling", 30.0)])
    assert choice is not None and choice.robot == "b"
    assert [c["state"] for c in choice.record()["candidates"]] == ["taken_over", "patrolling"]
    # nor when no planner finds a way
    assert choose(25.0, [_c("a", "taken_over", None, straight=1.0)]) is None
    # and one the planner reaches does not keep a free robot without a plan from going
    choice = choose(25.0, [_c("a", "taken_over", 1.0), _c("b", "idle", None, straight=4.0)])
    assert choice is not None and choice.robot == "b" and "straight line" in choice.why


def test_a_paused_robot_goes_only_when_no_free_robot_can() -> None:
    choice = choose(25.0, [_c("a", "paused", 1.0), _c("b", "patrolling", 30.0)])
    assert choice is not None and choice.robot == "b"
    choice = choose(25.0, [_c("a", "paused", 1.0), _c("b", "patrolling", None)])
    assert choice is not None and choice.robot == "a" and not choice.preempts
    assert "no free robot can go" in choice.why
    # before a responding robot is taken off a lower alarm
    choice = choose(25.0, [_c("a", "paused", 9.0), _c("b", "responding", 1.0, handling=21.0)])
    assert choice is not None and choice.robot == "a" and not choice.preempts
    # and, with no planner finding a way, after the free ones
    choice = choose(
        25.0, [_c("a", "paused", None, straight=1.0), _c("b", "idle", None, straight=5.0)]
    )
    assert choice is not None and choice.robot == "b"


def test_an_alarm_that_ends_while_the_patrol_is_paused_leaves_it_suspended() -> None:
    """Resumed, its timers (wait, timeout, questions) ran on through the operator's pause."""
    from types import SimpleNamespace

    from eva_missions.watch import resume_after_alarm

    class Leaf:
        children: list = []
        resumed = 0

        def iterate(self):
            yield self

        def on_resume(self) -> None:
            self.resumed += 1

    events: list[str] = []
    leaf = Leaf()
    executive = SimpleNamespace(
        paused=True,
        tree=SimpleNamespace(root=leaf),
        ctx=SimpleNamespace(record=lambda kind, *_, **__: events.append(kind)),
    )
    resume_after_alarm(executive, "gd-1")  # type: ignore[arg-type]
    assert leaf.resumed == 0 and events == ["alarm_ended_while_paused"]
    executive.paused = False
    resume_after_alarm(executive, "gd-1")  # type: ignore[arg-type]
    assert leaf.resumed == 1 and events[-1] == "resumed_after_alarm"
