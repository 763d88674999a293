"""HaltWatch: after a skill is halted inside the tree, the robot's stop is confirmed."""

from __future__ import annotations

from eva_missions.executive import STOP_WAIT_S, HaltWatch

MOVING = {"velocity": {"linear": 0.2, "angular": 0.0}}
STILL = {"velocity": {"linear": 0.0, "angular": 0.0}}


def test_the_stop_is_confirmed_with_the_time_it_took() -> None:
    watch = HaltWatch()
    watch.halted(3.0, goals_sent=1)
    assert watch.look(3.1, MOVING, 1) is None
    assert watch.look(3.2, STILL, 1) == ("robot_stopped", 0.2)
    assert watch.look(3.3, STILL, 1) is None  # once


def test_a_robot_still_moving_after_the_budget_is_reported() -> None:
    watch = HaltWatch()
    watch.halted(3.0, goals_sent=1)
    assert watch.look(3.0 + STOP_WAIT_S - 0.1, MOVING, 1) is None
    assert watch.look(3.0 + STOP_WAIT_S, MOVING, 1) == ("robot_not_stopped", STOP_WAIT_S)


def test_a_new_goal_or_a_takeover_ends_the_watch_without_a_word() -> None:
    watch = HaltWatch()
    watch.halted(3.0, goals_sent=1)
    assert watch.look(3.1, MOVING, 2) is None  # the guard drives somewhere
    assert watch.look(4.0, MOVING, 2) is None  # and nothing is reported later
    watch.halted(5.0, goals_sent=2)
    assert watch.look(5.1, {**MOVING, "teleop": True}, 2) is None
    assert watch.look(6.0, MOVING, 2) is None


def test_a_second_halt_while_watching_keeps_the_first_time() -> None:
    watch = HaltWatch()
    watch.halted(3.0, goals_sent=1)
    watch.halted(3.1, goals_sent=1)
    assert watch.look(3.3, STILL, 1) == ("robot_stopped", 0.3)
