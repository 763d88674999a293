"""``gas_check``: an independent measurement: average N readings of the robot's detector."""

from __future__ import annotations

import math
from typing import Any

from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.protocol import GoalResult
from skills.base import ActionSkill
from skills.gas_survey import FreshReadings


class GasCheck(ActionSkill):
    """Optionally drive to ``at`` first; then take ``samples`` fresh readings (2 Hz).

    Output ``{mean, std, n, above, threshold, first_sample_t}``; ``above`` compares the
    mean with ``threshold``. A detector that gives no reading for ``timeout`` fails
    with ``no_data``.
    """

    action = "navigate"
    needs = ("gas",)

    def on_start(self) -> None:
        super().on_start()
        self.samples: list[float] = []
        self.fresh = FreshReadings()
        self.first_sample_t: float | None = None
        self.driving = self.args.get("at") is not None

    def make_goal(self) -> dict[str, Any] | None:
        return {"pose": [float(v) for v in self.args["at"]], "tolerance": 0.15}

    def on_tick(self) -> Status:
        if self.driving:
            return super().on_tick()
        return self._sample()

    def on_success(self, result: GoalResult) -> Status:
        self.driving = False
        self.started_at = self.ctx.now()
        return Status.RUNNING

    def timeout(self) -> float | None:
        return float(self.args["timeout"])

    def _sample(self) -> Status:
        reading = self.fresh.take(self.backend.snapshot)
        if reading is not None:
            level, t = reading
            self.samples.append(level)
            if self.first_sample_t is None:
                self.first_sample_t = t
                self.ctx.record("gas_first_sample", self.name, level=level)
        self.feedback(samples=f"{len(self.samples)}/{self.args['samples']}")
        if len(self.samples) >= int(self.args["samples"]):
            return self._finish()
        if self.elapsed() > float(self.args["timeout"]):
            return self.fail("no_data", f"{len(self.samples)} readings in {self.elapsed():.0f} s")
        return Status.RUNNING

    def _finish(self) -> Status:
        n = len(self.samples)
        mean = sum(self.samples) / n
        std = math.sqrt(sum((s - mean) ** 2 for s in self.samples) / max(1, n - 1))
        threshold = float(self.args["threshold"])
        result = {
            "mean": round(mean, 3),
            "std": round(std, 3),
            "n": n,
            "above": mean > threshold,
            "threshold": threshold,
            "first_sample_t": self.first_sample_t,
        }
        self.output(result)
        self.ctx.record("gas_check", self.name, **result)
        return Status.SUCCESS


GasCheck.manifest = Manifest(
    name="gas_check",
    doc="Average N readings of the robot's gas detector, optionally at a pose.",
    args=(
        Arg("samples", "int", 10, "readings to average", None, 1, 1000),
        Arg("at", "pose", None, "drive here first (optional)", "m"),
        Arg(
            "threshold",
            "float",
            17.7,
            "level that counts as gas present, in the detector's unit (%LEL on the "
            "simulator; report.json gas_readings give it)",
            None,
            0.0,
            1000.0,
        ),
        Arg(
            "timeout",
            "float",
            120.0,
            "fail with no_data when readings take longer",
            "s",
            1.0,
            3600.0,
        ),
        Arg("output", "str", "", "blackboard variable for {mean, std, n, above, threshold}"),
    ),
    outputs=("mean", "std", "n", "above"),
    failure_reasons=("no_data", "invalid_goal", "unreachable", "backend_lost"),
    factory=GasCheck,
)
