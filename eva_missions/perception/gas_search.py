"""Gas source search: a compass search on the detector's mean reading.

A survey route that passes a metre or two from a leak places it no better than that:
on a real plume the gas is carried downwind and comes and goes, so the map of a survey
peaks where the route crossed the plume, not at the source. What places a source is
measuring near it. :class:`SourceSearch` is the plan of a local search that does so,
without a wind sensor: the mean concentration of a plume is highest at its source and
falls off downwind and across, so the search climbs it.

Each round measures the mean reading at the centre and at ``points`` places on a ring of
``radius`` around it (the robot stands at each for a dwell long enough for the detector
to respond, which the caller decides). The place with the highest mean becomes the new
centre; when the centre itself is highest, the ring shrinks by ``shrink``. The search
ends when the ring is smaller than ``min_radius`` or after ``max_rounds`` rounds. A
place that cannot be reached (in a wall, no path) is skipped. A place measured in an
earlier round is not measured again. A start that cannot be stood on (the survey's
estimate of a leak against a wall, or inside plant) is left for the best place of its
ring, and the search climbs on from there: it ends at the reachable place with the most
gas, as near the source as the robot can stand.

This is pattern search (Hooke and Jeeves 1961; compass search as in Kolda, Lewis and
Torczon 2003, SIAM Review 45) on a noisy function, the "chemotaxis" of the mobile robot
olfaction literature (Lilienthal and Duckett 2004; Kowadlo and Russell 2008 review
plume tracking). Its answer is the last centre, where the mean was highest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

Point = tuple[float, float]


@dataclass
class Measurement:
    """The mean reading at a place, from ``samples`` readings (``None``: not reached)."""

    point: Point
    level: float | None
    samples: int = 0

    def to_record(self) -> dict[str, float | int | None]:
        return {
            "x": round(self.point[0], 3),
            "y": round(self.point[1], 3),
            "level": None if self.level is None else round(self.level, 3),
            "samples": self.samples,
        }


@dataclass
class SourceSearch:
    """The plan of the search (see the module docstring); the caller drives the robot.

    Use: ``while not search.done: p = search.next_point(); ... search.measured(p, mean,
    n)`` (or ``search.skipped(p)`` when ``p`` cannot be reached). ``estimate`` is the
    current centre.
    """

    start: Point
    radius: float = 0.8
    shrink: float = 0.6
    min_radius: float = 0.25
    points: int = 8
    max_rounds: int = 8
    centre: Point = field(init=False)
    rounds: int = field(init=False, default=0)
    done: bool = field(init=False, default=False)
    history: list[Measurement] = field(init=False, default_factory=list)
    _todo: list[Point] = field(init=False, default_factory=list)
    _round: list[Measurement] = field(init=False, default_factory=list)
    _known: dict[Point, Measurement] = field(init=False, default_factory=dict)

    def __post_init__(self) -> None:
        if not (self.radius > 0 and 0 < self.shrink < 1 and self.min_radius > 0):
            raise ValueError("radius and min_radius must be > 0 and shrink in (0, 1)")
        if self.points < 3 or self.max_rounds < 1:
            raise ValueError("at least 3 points a ring and 1 round")
        self.centre = (float(self.start[0]), float(self.start[1]))
        self._begin_round()

    @property
    def estimate(self) -> Point:
        return self.centre

    def next_point(self) -> Point:
        """The next place to measure (only while not ``done``)."""
        if self.done or not self._todo:
            raise RuntimeError("the search is over")
        return self._todo[0]

    def measured(self, point: Point, level: float, samples: int = 1) -> None:
        """The mean reading at ``point`` (the one :meth:`next_point` gave)."""
        self._record(Measurement(point, float(level), int(samples)))

    def skipped(self, point: Point) -> None:
        """``point`` could not be reached or measured."""
        self._record(Measurement(point, None, 0))

    # -- internals ---------------------------------------------------------------------
    def _record(self, measurement: Measurement) -> None:
        if self.done or not self._todo or measurement.point != self._todo[0]:
            raise RuntimeError("measure the point next_point() gave")
        self._todo.pop(0)
        self._known[measurement.point] = measurement
        self._round.append(measurement)
        self.history.append(measurement)
        if not self._todo:
            self._end_round()

    def _begin_round(self) -> None:
        cx, cy = self.centre
        ring = [
            (
                cx + self.radius * math.cos(2 * math.pi * k / self.points),
                cy + self.radius * math.sin(2 * math.pi * k / self.points),
            )
            for k in range(self.points)
        ]
        self._round = [self._known[p] for p in [self.centre, *ring] if p in self._known]
        self._todo = [p for p in [self.centre, *ring] if p not in self._known]
        if not self._todo:
            self._end_round()

    def _end_round(self) -> None:
        self.rounds += 1
        reached = [m for m in self._round if m.level is not None]
        if not reached:  # nothing on this ring could be measured: stop where we are
            self.done = True
            return
        best = max(reached, key=lambda m: m.level if m.level is not None else -math.inf)
        if best.point == self.centre:
            self.radius *= self.shrink
        self.centre = best.point
        if self.radius < self.min_radius or self.rounds >= self.max_rounds:
            self.done = True
            return
        self._begin_round()
