"""Which robot of a fleet answers an alarm: the one that can be there soonest.

Every robot whose backend is alive is a candidate, with its state:

* ``idle``: no mission (its background mission ended, or it has none);
* ``patrolling``: running the background mission (suspended in place to answer);
* ``responding``: answering another alarm;
* ``paused``: its background mission paused by an operator (``eva pause``);
* ``taken_over``: driven by an operator (teleop).

A robot taken over is never sent (its alarm waits for another robot, or for the
release); a paused one only when no free robot can go (the gas comes before the pause,
as for one robot; its background mission stays paused after the response).

Free robots (idle or patrolling) are ranked idle first, then by time to arrive: the
length of the path the robot's own planner would drive (the backend's ``plan``
service) over the fleet's nominal speed. A robot whose planner finds no path is not a
candidate; a backend without a planner gets the straight-line distance times
``DETOUR_FACTOR`` (marked ``planned: false`` in the record). When no robot is free (nor
paused), a responding robot is taken off its alarm only for an alarm of a higher level
(the alarm it leaves goes back to the queue); otherwise the alarm waits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

# The fleet's robots are of one kind (a TurtleBot3 Waffle Pi: 0.26 m/s at most); along a
# planned path, turns and slowing down included, its navigator averages about this. Only
# the ranking and the recorded ETA use it (on the 50 m x 30 m deck benchmark the ETA at
# dispatch was within 3 s of the alarm-to-first-sample time).
ROBOT_SPEED_M_S = 0.22
# A path around a platform's equipment is longer than the straight line; a planner-less
# backend's estimate is inflated by this so that a robot with a real plan of the same
# straight distance is preferred (its number is trustworthy).
DETOUR_FACTOR = 1.5
STATES = ("idle", "patrolling", "responding", "paused", "taken_over")
FREE = ("idle", "patrolling")  # the states a robot is sent from first
HELD = "paused"  # sent from only when no free robot can go
PLAN_TIMEOUT_S = 2.0  # wall seconds for one robot's plan; past it, the straight line
STANDOFF_M = 0.5  # where gas_alarm_response stands to measure (its default standoff)


@dataclass(frozen=True)
class Candidate:
    """One robot as the dispatcher sees it when an alarm is due."""

    robot: str
    state: str
    straight_m: float  # from its estimated pose to the detector
    length_m: float | None  # planned path length; None: its planner found no path
    planned: bool = True  # False: the backend has no planner (straight-line estimate)
    handling_level: float | None = None  # level of the alarm it is answering

    @property
    def reachable(self) -> bool:
        return self.length_m is not None or not self.planned

    @property
    def distance_m(self) -> float:
        """The distance the ranking uses."""
        if self.planned and self.length_m is not None:
            return self.length_m
        return self.straight_m * DETOUR_FACTOR

    @property
    def eta_s(self) -> float:
        return self.distance_m / ROBOT_SPEED_M_S

    def record(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "state": self.state,
            "reachable": self.reachable,
            "length_m": None if self.length_m is None else round(self.length_m, 2),
            "planned": self.planned,
            "eta_s": round(self.eta_s, 1) if self.reachable else None,
        }


@dataclass(frozen=True)
class Choice:
    """The robot that answers, and why (kept in ``watch.json``)."""

    robot: str
    preempts: bool
    why: str
    candidates: tuple[Candidate, ...]

    def record(self) -> dict[str, Any]:
        return {
            "robot": self.robot,
            "why": self.why,
            "preempts": self.preempts,
            "candidates": [c.record() for c in self.candidates],
        }


def may_answer(level: float, state: str, handling_level: float | None) -> bool:
    """Whether a robot could be chosen for an alarm of ``level`` at all, by :func:`choose`'s
    rule: it is free, or it is answering a lower alarm. While no robot may, the fleet
    need not ask any planner (a waiting alarm would re-plan every tick)."""
    if state in FREE or state == HELD:
        return True
    return state == "responding" and handling_level is not None and handling_level < level


def choose(level: float, candidates: list[Candidate]) -> Choice | None:
    """The robot to answer an alarm of ``level``, or None: the alarm waits."""
    reachable = [c for c in candidates if c.reachable]
    free = [c for c in reachable if c.state in FREE]
    if free:
        best = min(free, key=lambda c: (c.state != "idle", c.eta_s, c.robot))
        others = [c for c in free if c is not best]
        why = _why(best, others)
        return Choice(best.robot, False, why, tuple(candidates))
    held = [c for c in reachable if c.state == HELD]
    if held:
        best = min(held, key=lambda c: (c.eta_s, c.robot))
        why = f"{_reach(best)}; no free robot can go, so a paused one does"
        return Choice(best.robot, False, why, tuple(candidates))
    lower = [
        c
        for c in reachable
        if c.state == "responding" and c.handling_level is not None and c.handling_level < level
    ]
    if lower:
        best = min(lower, key=lambda c: (c.eta_s, c.robot))
        why = (
            f"every robot is answering an alarm; {best.robot}'s is of a lower level "
            f"({best.handling_level:g} < {level:g}) and it is {best.eta_s:.0f} s away"
        )
        return Choice(best.robot, True, why, tuple(candidates))
    unplanned = [c for c in candidates if c.state in (*FREE, HELD) and not c.reachable]
    # (a robot taken over, reachable or not, tells nothing of the map: it is not sent)
    if not [c for c in reachable if c.state != "taken_over"] and unplanned:
        # No planner found a way (a map that is out of date, a detector deep in plant):
        # the response mission still tries, from the robot nearest in a straight line.
        rank = {"idle": 0, "patrolling": 1, HELD: 2}
        best = min(unplanned, key=lambda c: (rank[c.state], c.straight_m, c.robot))
        why = (
            f"no robot's planner found a path; {best.robot} is the nearest in a straight "
            f"line ({best.straight_m:.1f} m)"
        )
        return Choice(best.robot, False, why, tuple(candidates))
    return None


def _reach(best: Candidate) -> str:
    how = "planned path" if best.planned else "straight line (no planner)"
    return f"{best.state}, {best.distance_m:.1f} m by {how}, about {best.eta_s:.0f} s away"


def _why(best: Candidate, others: list[Candidate]) -> str:
    text = _reach(best)
    if not others:
        return text + "; the only free robot"
    if best.state == "idle" and any(c.state != "idle" for c in others):
        return text + "; idle robots go first"
    runner_up = min(others, key=lambda c: c.eta_s)
    return text + f"; the next, {runner_up.robot}, about {runner_up.eta_s:.0f} s"


def straight_distance(pose: tuple[float, float, float], target: list[float]) -> float:
    """Metres from an estimated pose ``(x, y, yaw)`` to ``target`` ([x, y])."""
    return math.hypot(float(target[0]) - pose[0], float(target[1]) - pose[1])


def plan_length(backend: Any, target: list[float]) -> tuple[float | None, bool]:
    """``(length, planned)`` from the robot's ``plan`` service (docs/protocol.md):
    ``(metres, True)``, ``(None, True)`` when its planner finds no path, ``(None, False)``
    when the backend has no planner or does not answer in time.

    A mounted detector usually stands on a wall or in plant, where no path ends: when
    the detector's own place is unreachable, the shortest path to a point of the ring
    the response stands on (``STANDOFF_M`` around it) counts."""
    length, planned = _plan(backend, target)
    if length is not None or not planned:
        return length, planned
    ring = [
        [target[0] + STANDOFF_M * math.cos(a), target[1] + STANDOFF_M * math.sin(a)]
        for a in (k * math.pi / 4 for k in range(8))
    ]
    lengths = [found for point in ring if (found := _plan(backend, point)[0]) is not None]
    return (min(lengths) + STANDOFF_M if lengths else None), True


def _plan(backend: Any, target: list[float]) -> tuple[float | None, bool]:
    from eva_missions.transport.errors import RemoteError, TransportError

    try:
        answer = backend.call(
            "plan", {"goal": [float(target[0]), float(target[1])]}, PLAN_TIMEOUT_S
        )
    except (RemoteError, TransportError):
        return None, False
    if not answer.get("reachable"):
        return None, True
    length = answer.get("length")
    return (float(length), True) if isinstance(length, (int, float)) else (None, False)
