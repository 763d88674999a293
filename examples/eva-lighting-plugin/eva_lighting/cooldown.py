"""``cooldown: {seconds: S, do: NODE}``: run a node at most once every S seconds (a
plugin node type).

When the child last finished less than ``seconds`` ago (mission time), ``cooldown``
succeeds at once without ticking it; otherwise it ticks the child and returns what the
child returns. Useful inside a patrol loop for a check that need not run every lap.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import TYPE_CHECKING

import py_trees
from py_trees.common import Status

from eva_missions.language.fields import literal_fields
from eva_missions.manifest import REQUIRED, Arg
from eva_missions.nodes.base import LanguageDecorator, tick_child

if TYPE_CHECKING:
    from eva_missions.language.compiler import Compiler
    from eva_missions.language.yaml_loader import Node

SECONDS = Arg("seconds", "float", REQUIRED, "least time between two runs", "s", 0.0, 86400.0)


class Cooldown(LanguageDecorator):
    """Skips its child (SUCCESS) until ``seconds`` of mission time have passed since it
    last finished. ``self.ctx`` is the mission's context (its clock is the backend's)."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour, seconds: float) -> None:
        super().__init__(name, child)
        self.seconds = seconds
        self.finished_at: float | None = None

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        now = self.ctx.now()
        cooling = self.finished_at is not None and now - self.finished_at < self.seconds
        if cooling and self.status != Status.RUNNING:
            self.status = Status.SUCCESS
            yield self
            return
        yield from tick_child(self)
        if self.status in (Status.SUCCESS, Status.FAILURE):
            self.finished_at = self.ctx.now()

    def update(self) -> Status:  # not used: tick is overridden
        return self.decorated.status


def build_cooldown(
    compiler: Compiler, body: Node, kind: str, name: str
) -> py_trees.behaviour.Behaviour | None:
    """The builder Eva's compiler calls for a ``cooldown:`` node."""
    values, child_node = literal_fields(compiler, body, kind, (SECONDS,))
    child = compiler.build(child_node) if child_node is not None else None
    if values is None or child is None:
        return None
    return Cooldown(name, child, float(values["seconds"]))
