"""``gas_search``: climb the detector's mean reading from a first estimate to the source.

A survey map places a leak where the route crossed its plume, often a metre or more
downwind. This skill measures near it: a compass search
(:class:`eva_missions.perception.gas_search.SourceSearch`) drives to the centre and to a
ring of places around it, stands at each for ``dwell`` seconds reading the detector,
moves the centre to the place with the highest mean reading and shrinks the ring when the
centre itself is highest. Places that cannot be reached are skipped. The answer is the
last centre; every measurement goes to the output and the report's ``gas.search``.
"""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.perception.gas_search import Point, SourceSearch
from eva_missions.protocol import GoalResult
from skills.base import ActionSkill
from skills.gas_survey import FreshReadings

# Goal outcomes that mean "this place cannot be stood on": skip it, search on.
UNREACHABLE = ("invalid_goal", "unreachable", "blocked", "no_progress")


class GasSearch(ActionSkill):
    """Compass search for the gas source (see the module docstring)."""

    action = "navigate"
    needs = ("gas",)

    def on_start(self) -> None:
        super().on_start()
        self.search: SourceSearch | None = None
        self.point: Point | None = None
        self.dwell_until: float | None = None
        self.levels: list[float] = []
        self.fresh = FreshReadings()
        start = self._start_point()
        if start is None:
            self.fail(
                "no_start", "no start: give 'start' or run gas_map first (it found no source)"
            )
            return
        self.search = SourceSearch(
            start,
            radius=float(self.args["radius"]),
            min_radius=float(self.args["min_radius"]),
            max_rounds=int(self.args["max_rounds"]),
        )

    def _start_point(self) -> Point | None:
        start = self.args.get("start")
        if start is None:
            # The survey map's model-free estimate (the centroid of its peak), as gas_map
            # wrote it: its cone fit assumes a plume shape that a search need not, and on
            # a real plume it is often the farther of the two.
            survey = self.ctx.report_extra.get("gas", {}).get("map") or {}
            start = survey.get("centroid") or survey.get("source")
        if isinstance(start, dict):
            return (float(start["x"]), float(start["y"]))
        if isinstance(start, list | tuple) and len(start) >= 2:
            return (float(start[0]), float(start[1]))
        return None

    # -- driving -----------------------------------------------------------------------
    def make_goal(self) -> dict[str, Any] | None:
        assert self.search is not None
        if self.search.done:
            return None
        self.point = self.search.next_point()
        return {"pose": [self.point[0], self.point[1]], "tolerance": 0.1}

    def on_tick(self) -> Status:
        if self.dwell_until is None:
            return super().on_tick()
        self._read()
        self._report_progress()
        if self.ctx.now() < self.dwell_until:
            return Status.RUNNING
        assert self.search is not None and self.point is not None
        if self.levels:
            level = sum(self.levels) / len(self.levels)
            self.search.measured(self.point, level, len(self.levels))
        else:
            self.search.skipped(self.point)
        self.dwell_until = None
        return self._next()

    def on_success(self, result: GoalResult) -> Status:
        self.dwell_until = self.ctx.now() + float(self.args["dwell"])
        self.levels = []
        return Status.RUNNING

    def on_aborted(self, reason: str) -> Status:
        if reason not in UNREACHABLE or self.search is None or self.point is None:
            return self.fail(reason)
        self.search.skipped(self.point)
        return self._next()

    def on_no_goal(self) -> Status:
        return self._finish()

    def _next(self) -> Status:
        goal = self.make_goal()
        if goal is None:
            return self._finish()
        refused = self.send(goal)
        return Status.RUNNING if refused is None else refused

    def _read(self) -> None:
        reading = self.fresh.take(self.backend.snapshot)
        if reading is not None:
            self.levels.append(reading[0])

    def _report_progress(self) -> None:
        assert self.search is not None
        self.feedback(
            round=self.search.rounds + 1,
            radius=round(self.search.radius, 2),
            readings=len(self.levels),
        )

    def _finish(self) -> Status:
        assert self.search is not None
        x, y = self.search.estimate
        measured = [m.to_record() for m in self.search.history]
        result = {
            "x": round(x, 3),
            "y": round(y, 3),
            "method": "search",
            "rounds": self.search.rounds,
            "radius": round(self.search.radius, 3),
            "measurements": measured,
        }
        self.ctx.report_extra.setdefault("gas", {})["search"] = result
        self.output(result)
        self.ctx.record(
            "gas_search",
            self.name,
            source={"x": result["x"], "y": result["y"]},
            rounds=result["rounds"],
            places=len(measured),
        )
        return Status.SUCCESS


GasSearch.manifest = Manifest(
    name="gas_search",
    doc="Search for the gas source: climb the detector's mean reading from a first estimate.",
    args=(
        Arg(
            "start",
            "target",
            None,
            "where to begin: [x, y] or a record with x and y (default: gas_map's mean-map "
            "centroid)",
            "m",
        ),
        Arg("radius", "float", 0.8, "first ring radius", "m", 0.1, 5.0),
        Arg("min_radius", "float", 0.25, "stop when the ring is smaller than this", "m", 0.05, 5.0),
        Arg(
            "dwell", "float", 8.0, "reading time at each place (detector response)", "s", 0.5, 120.0
        ),
        Arg("max_rounds", "int", 8, "most rings", None, 1, 100),
        Arg("timeout", "float", 1800.0, "give up (and stop) after this long", "s", 1.0, 86400.0),
        Arg("output", "str", "", "blackboard variable for {x, y, rounds, measurements}"),
    ),
    outputs=("x", "y", "method", "rounds", "radius", "measurements"),
    failure_reasons=("no_start", "timeout", "backend_lost"),
    factory=GasSearch,
)
