"""Gas survey skills: ``record_gas`` logs the detector all the time, ``gas_map`` maps it.

``record_gas`` never finishes by itself (run it beside the route in a ``parallel`` with
policy ``one``): every fresh reading of the robot's detector goes with the estimated
pose into the report's ``gas.readings``. ``gas_map`` turns the readings into a Kernel
DM+V map (mean, variance, confidence), estimates the source with its uncertainty,
triangulates the IR leak from the bearings ``ir_scan`` recorded, and writes the report's
``gas`` section and ``heatmap_data.npy``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from py_trees.common import Status

from eva_missions.manifest import Arg, Manifest
from eva_missions.perception.gas_map import GasMapParams, KernelDMV
from eva_missions.perception.ir import triangulate
from eva_missions.protocol import Snapshot
from skills.base import Skill

MARGIN_M = 1.0  # the map extends this far beyond the readings


def gas_section(ctx) -> dict[str, Any]:
    return ctx.report_extra.setdefault("gas", {})


class FreshReadings:
    """The detector's readings in the snapshots, each once: the snapshot repeats the
    last reading (``gas``, stamped ``gas_t``) until the detector gives a new one."""

    def __init__(self) -> None:
        self.last_t: float | None = None

    def take(self, snapshot: Snapshot) -> tuple[float, float] | None:
        """The snapshot's reading and its time if it is new since the last call."""
        level, t = snapshot.get("gas"), snapshot.get("gas_t")
        if level is None or t is None or t == self.last_t:
            return None
        self.last_t = t
        return float(level), float(t)


class RecordGas(Skill):
    needs = ("gas",)

    def on_start(self) -> None:
        self.fresh = FreshReadings()
        self.readings = gas_section(self.ctx).setdefault("readings", [])

    def on_tick(self) -> Status:
        reading = self.fresh.take(self.backend.snapshot)
        if reading is not None:
            x, y, _ = self.backend.pose
            self.readings.append([round(x, 3), round(y, 3), reading[0]])
        self.feedback(readings=len(self.readings))
        return Status.RUNNING


class GasMapSkill(Skill):
    def on_tick(self) -> Status:
        gas = gas_section(self.ctx)
        readings = np.asarray(gas.get("readings", []), dtype=float).reshape(-1, 3)
        if len(readings) < int(self.args["min_readings"]):
            return self.fail(
                "no_data", f"{len(readings)} readings; at least {self.args['min_readings']} needed"
            )
        lo, hi = readings[:, :2].min(axis=0) - MARGIN_M, readings[:, :2].max(axis=0) + MARGIN_M
        width = self.args["kernel_width"]
        mapper = KernelDMV((lo[0], hi[0], lo[1], hi[1]), GasMapParams(kernel_width=width or None))
        mapper.add_many(readings[:, :2], readings[:, 2])
        gas_map = mapper.compute()
        record = gas_map.to_record()
        if self.ctx.report_dir is not None:
            self.ctx.report_dir.mkdir(parents=True, exist_ok=True)
            np.save(self.ctx.report_dir / "heatmap_data.npy", gas_map.mean.astype(np.float32))
            record["heatmap"] = "heatmap_data.npy"
        gas["map"] = record
        leak = self._ir_leak(gas.get("ir_observations", []))
        if leak is not None:
            gas["ir_leak"] = leak
        self.output({"source": record.get("source"), "ir_leak": leak})
        self.ctx.record(
            "gas_map", self.name, readings=len(readings), source=record.get("source"), ir_leak=leak
        )
        return Status.SUCCESS

    @staticmethod
    def _ir_leak(observations: list[dict[str, Any]]) -> dict[str, Any] | None:
        rays = [(o["x"], o["y"], o["bearing"]) for o in observations]
        result = triangulate(rays) if len(rays) >= 2 else None
        return result.to_record() if result is not None else None


RecordGas.manifest = Manifest(
    name="record_gas",
    doc="Log every reading of the robot's gas detector with the pose (runs until halted).",
    factory=RecordGas,
    failure_reasons=("backend_lost",),
)
GasMapSkill.manifest = Manifest(
    name="gas_map",
    doc="Kernel DM+V gas map, source estimate and IR leak triangulation from the survey.",
    args=(
        Arg(
            "kernel_width",
            "float",
            0.0,
            "kernel width (0: chosen by cross-validation)",
            "m",
            0.0,
            2.0,
        ),
        Arg("min_readings", "int", 10, "fewest readings to map", None, 1, 100000),
        Arg("output", "str", "", "blackboard variable for {source, ir_leak}"),
    ),
    outputs=("source", "ir_leak"),
    failure_reasons=("no_data",),
    factory=GasMapSkill,
)
