"""Test doubles for the language tests: a fake backend, small fake skills and a tick loop
(no simulator needed). Tests import it as ``from node_doubles import ...`` (``tests/`` is on
the path, as for ``conftest``).

``fake_skills()`` registers ``fake_route`` and ``fake_action`` for the duration of a
``with`` block (they are not part of the product's skill set).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import py_trees
from py_trees.common import Status

from eva_missions.context import Event, MissionContext
from eva_missions.language.compiler import CompiledMission, compile_mission
from eva_missions.manifest import Arg, Manifest
from eva_missions.registry import default_registry
from skills.base import Skill


class FakeBackend:
    """``time`` and ``snapshot`` like the real Backend; ``advance`` moves the clock."""

    goals_sent = 0  # the real Backend counts its send_goal calls

    def __init__(self, battery: float = 1.0) -> None:
        self.time = 0.0
        self.snapshot: dict[str, Any] = {"battery": battery, "t": 0.0, "teleop": False}

    def advance(self, dt: float) -> None:
        self.time = round(self.time + dt, 9)
        self.snapshot["t"] = self.time


class FakeRoute(Skill):
    """Visits ``points`` checkpoints, ``ticks`` ticks each; progress on the blackboard
    (``<node>.progress``) so a halted route resumes at its checkpoint; counts goals."""

    def on_start(self) -> None:
        key = f"{self.name}.progress"
        progress = self.ctx.blackboard.get(key)
        if not progress or progress["done"]:
            progress = {"index": 0, "done": False}
            self.ctx.blackboard[key] = progress
        self.progress = progress
        self.count = 0
        self.ctx.blackboard[f"{self.name}.goals"] = (
            self.ctx.blackboard.get(f"{self.name}.goals", 0) + 1
        )
        self.ctx.record("goal_sent", self.name, checkpoint=progress["index"])

    def on_tick(self) -> Status:
        self.count += 1
        if self.count >= int(self.args["ticks"]):
            self.count = 0
            self.ctx.record("checkpoint_reached", self.name, index=self.progress["index"])
            self.progress["index"] += 1
            if self.progress["index"] >= int(self.args["points"]):
                self.progress["done"] = True
                return Status.SUCCESS
        return Status.RUNNING

    def on_halted(self) -> None:
        self.ctx.record("goal_cancelled", self.name, checkpoint=self.progress["index"])


class FakeAction(Skill):
    """RUNNING for ``ticks`` ticks, then ``result``; counts its starts in ``<node>.starts``;
    writes ``value`` to ``output`` when it succeeds."""

    def on_start(self) -> None:
        self.count = 0
        key = f"{self.name}.starts"
        self.ctx.blackboard[key] = self.ctx.blackboard.get(key, 0) + 1

    def on_tick(self) -> Status:
        self.count += 1
        if self.count < int(self.args["ticks"]):
            return Status.RUNNING
        if self.args["result"] == "failure":
            return self.fail(str(self.args["reason"]))
        self.output(self.args["value"])
        return Status.SUCCESS

    def on_halted(self) -> None:
        self.ctx.record("goal_cancelled", self.name)


FAKE_MANIFESTS = (
    Manifest(
        "fake_route",
        "test: checkpoints with progress on the blackboard",
        (
            Arg("points", "int", 3, "checkpoints", None, 1, 100),
            Arg("ticks", "int", 2, "ticks per checkpoint", None, 1, 100),
        ),
        factory=FakeRoute,
    ),
    Manifest(
        "fake_action",
        "test: runs N ticks then succeeds or fails",
        (
            Arg("ticks", "int", 1, "ticks until done", None, 1, 1000),
            Arg("result", "enum", "success", "outcome", choices=("success", "failure")),
            Arg("reason", "str", "failed", "failure reason"),
            Arg("value", "any", None, "output value"),
            Arg("output", "str", "", "blackboard variable"),
        ),
        outputs=("value",),
        failure_reasons=("failed",),
        factory=FakeAction,
    ),
)


@contextmanager
def fake_skills() -> Iterator[None]:
    """Add the fake skills to the default registry while the block runs."""
    skills = default_registry().skills
    for manifest in FAKE_MANIFESTS:
        manifest.factory.manifest = manifest  # type: ignore[union-attr]
        skills[manifest.name] = manifest
    try:
        yield
    finally:
        for manifest in FAKE_MANIFESTS:
            skills.pop(manifest.name, None)


def compile_text(
    directory: Path, text: str, params: dict[str, Any] | None = None, name: str = "mission.yaml"
) -> CompiledMission:
    path = directory / name
    path.write_text(text)
    return compile_mission(path, params)


class Runner:
    """A compiled mission bound to a fresh context and fake backend; ``tick()`` once."""

    def __init__(
        self,
        compiled: CompiledMission | py_trees.behaviour.Behaviour,
        dt: float = 0.1,
        battery: float = 1.0,
    ) -> None:
        self.root = compiled.root if isinstance(compiled, CompiledMission) else compiled
        self.backend = FakeBackend(battery)
        params = compiled.mission.params if isinstance(compiled, CompiledMission) else {}
        self.ctx = MissionContext(params=params)
        self.ctx.backend = self.backend  # type: ignore[assignment]
        self.dt = dt
        for node in self.root.iterate():
            node.setup(context=self.ctx)

    def tick(self, n: int = 1) -> Status:
        for _ in range(n):
            self.backend.advance(self.dt)
            self.root.tick_once()
        return self.root.status

    def run(self, limit: int = 1000) -> Status:
        for _ in range(limit):
            status = self.tick()
            if status in (Status.SUCCESS, Status.FAILURE):
                return status
        return self.root.status

    def events(self, kind: str) -> list[Event]:
        return [e for e in self.ctx.events if e["type"] == kind]
