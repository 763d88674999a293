"""The planned path in the navigate action's feedback (eva_backend.plans): decimated, kept
on the goal's record, ``plan_rev`` in the snapshot, the plan itself in ``result``; and the
simulator driver's navigator provides it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from conftest import VG12, wait_until

from eva_backend.driver import MotionGoal
from eva_backend.goals import GoalTable
from eva_backend.messages import EXECUTING, GoalRecord, Progress
from eva_backend.plans import MAX_PLAN_POINTS, PLAN_MIN_PERIOD_S, decimate


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = 0.0 if not ab.any() else float(np.clip((p - a) @ ab / (ab @ ab), 0.0, 1.0))
    return float(np.hypot(*(p - (a + s * ab))))


def test_a_dense_plan_is_cut_to_at_most_50_points_that_keep_its_shape() -> None:
    angle = np.linspace(0.0, 3 * math.pi, 2000)  # a long spiral: no short form within 2 cm
    dense = np.column_stack([angle * np.cos(angle), angle * np.sin(angle)]) * 0.3
    plan = decimate(dense)
    assert plan is not None and 2 < len(plan) <= MAX_PLAN_POINTS
    assert plan[0] == [round(v, 2) for v in dense[0]]
    assert plan[-1] == [round(v, 2) for v in dense[-1]]
    points = np.asarray(plan)
    worst = max(
        min(_segment_distance(p, points[i], points[i + 1]) for i in range(len(points) - 1))
        for p in dense[::10]
    )
    assert worst < 0.15, worst  # the shape is kept: within 15 cm of a 28 m spiral
    straight = decimate([[0.0, 0.0], [0.5, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert straight == [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]  # a corner stays, a line folds


def test_what_is_not_a_plan_gives_none() -> None:
    for bad in ([], [[1.0]], [[0.0, math.nan]], "path", [[0, 0], ["a", 1]], 5):
        assert decimate(bad) is None, bad


class _Planner(MotionGoal):
    """A runner whose feedback carries ``plan`` (what the driver hands over)."""

    def __init__(self) -> None:
        self.plan: object = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]])

    def poll(self) -> Progress:
        return Progress(EXECUTING, {"distance_remaining": 2.0, "plan": self.plan})  # type: ignore[typeddict-item]

    def cancel(self) -> None:
        pass


def test_the_goal_table_keeps_the_plan_and_counts_its_changes() -> None:
    table, runner = GoalTable(lambda record: None), _Planner()
    record = GoalRecord("g1", "navigate", None, "accepted", started=0.0)
    table.begin(record, runner)
    table.poll(0.0)
    assert record.plan == [[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]] and record.plan_rev == 1
    assert "plan" not in record.feedback  # the record keeps it, not the raw feedback
    snapshot, result = record.to_wire(plan=False), record.to_wire()
    assert snapshot["feedback"] == {"distance_remaining": 2.0, "plan_rev": 1}
    assert result["feedback"]["plan"] == record.plan
    table.poll(0.1)  # the same object: not looked at again
    runner.plan = [[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]]  # another object, the same plan
    table.poll(PLAN_MIN_PERIOD_S + 0.1)
    assert record.plan_rev == 1
    runner.plan = [[0.0, 0.0], [0.0, 2.0]]  # replanned, too soon after the last look
    table.poll(PLAN_MIN_PERIOD_S + 0.2)
    assert record.plan_rev == 1
    table.poll(2 * PLAN_MIN_PERIOD_S + 0.2)  # at the low rate: taken
    assert record.plan == [[0.0, 0.0], [0.0, 2.0]] and record.plan_rev == 2


def test_the_simulator_serves_the_plan_of_a_navigate_goal(
    tmp_path: Path, sim_process, backend_of
) -> None:
    backend = backend_of(sim_process(VG12, "1"))
    goal = [1.0, -2.3]
    goal_id, rejection = backend.send_goal("navigate", {"pose": goal, "tolerance": 0.1})
    assert rejection is None

    def feedback() -> dict:
        return (backend.call("state").get("goals", {}).get(goal_id) or {}).get("feedback", {})

    assert wait_until(lambda: "plan_rev" in feedback(), 10), feedback()
    assert "plan" not in feedback()  # the snapshot stays small
    record = backend.rpc.call(backend.keys.action("navigate", "result"), {"goal_id": goal_id})
    plan = record["feedback"]["plan"]
    assert 2 <= len(plan) <= MAX_PLAN_POINTS
    assert math.dist(plan[-1], goal) < 0.15, plan[-1]  # it leads to the goal
    pose = backend.call("state")["pose"]
    assert math.dist(plan[0], (pose["x"], pose["y"])) < 0.6, (plan[0], pose)
    backend.cancel_goal("navigate", goal_id)
