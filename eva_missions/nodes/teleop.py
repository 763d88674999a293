"""Teleop override: while the operator holds takeover the mission is suspended.

``TeleopOverride`` wraps the mission (outside the guards). Each tick it reads
``ctx.backend.snapshot["teleop"]``: while true it suspends its child once
(:func:`~eva_missions.nodes.suspend.suspend_tree`, event ``teleop_takeover``) and
returns RUNNING without ticking it; on release it resumes the child in place
(``teleop_release``) and ticks it in the same tick.
"""

from __future__ import annotations

from collections.abc import Iterator

import py_trees
from py_trees.common import Status

from eva_missions.nodes.base import LanguageDecorator, tick_child
from eva_missions.nodes.suspend import resume_tree, suspend_tree


class TeleopOverride(LanguageDecorator):
    def __init__(self, name: str, child: py_trees.behaviour.Behaviour) -> None:
        super().__init__(name, child)
        self.overridden = False

    def held(self) -> bool:
        snapshot = getattr(self.ctx.backend, "snapshot", None) or {}
        return bool(snapshot.get("teleop", False))

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.held():
            if not self.overridden:
                self.overridden = True
                suspend_tree(self.decorated)
                self.ctx.record("teleop_takeover", self.name)
            self.status = Status.RUNNING
            yield self
            return
        if self.overridden:
            self.overridden = False
            resume_tree(self.decorated)
            self.ctx.record("teleop_release", self.name)
        yield from tick_child(self)

    def update(self) -> Status:  # not used: tick is overridden
        return self.decorated.status
