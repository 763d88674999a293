"""Guards: conditions checked every tick that preempt the mission's root while they hold.

``Guarded(name, root, guards)`` ticks like this:

1. No guard active: the guards' ``when`` expressions are evaluated in the order listed
   (first = highest priority). The first that holds becomes active: the mission root is
   suspended (:func:`~eva_missions.nodes.suspend.suspend_tree`: running skills cancel
   their goals, composites keep their progress) and a ``guard_preempt`` event is recorded.
2. A guard active: its ``do`` node is ticked, and runs to completion even if the
   condition clears meanwhile (a half-finished return to the dock is not abandoned).
   SUCCESS -> ``guard_done``; the conditions are re-checked at once: if one holds, its
   ``do`` starts on the next tick; if none holds the mission is resumed in place
   (``guard_resume``) and ticked in the same tick. FAILURE of a guard's ``do`` fails the
   mission (reason ``guard_failed``).
3. No guard holds: the mission root is ticked; its status is the node's status.

An expression that cannot be evaluated (e.g. a name not yet on the blackboard) counts as
false and is recorded once as a ``guard_error`` event.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import py_trees
from py_trees.common import Status

from eva_missions.language.expressions import Expression, ExpressionError
from eva_missions.language.values import ResolveError
from eva_missions.nodes.base import LanguageComposite, record_failure, restart, scope_of
from eva_missions.nodes.suspend import resume_tree, suspend_tree


@dataclass
class Guard:
    when: Expression
    node: py_trees.behaviour.Behaviour
    bindings: dict[str, Any] = field(default_factory=dict)


class Guarded(LanguageComposite):
    def __init__(self, name: str, root: py_trees.behaviour.Behaviour, guards: list[Guard]) -> None:
        super().__init__(name, [root, *(g.node for g in guards)])
        self.root = root
        self.guards = guards
        self.active: int | None = None
        self._errors: set[str] = set()

    def initialise(self) -> None:
        self.active = None

    def holding(self) -> int | None:
        """Index of the highest-priority guard whose condition holds now, or None."""
        for index, guard in enumerate(self.guards):
            try:
                if guard.when.evaluate(scope_of(self.ctx, guard.bindings)):
                    return index
            except (ExpressionError, ResolveError) as exc:
                if str(exc) not in self._errors:
                    self._errors.add(str(exc))
                    self.ctx.record("guard_error", self.name, guard=index, message=str(exc))
        return None

    def _preempt(self, index: int) -> None:
        if self.active is None:  # first guard of a run of guards: suspend the mission
            suspend_tree(self.root)
        self.active = index
        self.current_child = self.guards[index].node
        self.ctx.record(
            "guard_preempt", self.name, guard=index, when=self.guards[index].when.source
        )

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            restart(self)
        if self.active is None:
            index = self.holding()
            if index is not None:
                self._preempt(index)
        if self.active is not None:
            node = self.guards[self.active].node
            yield from node.tick()
            if node.status == Status.RUNNING:
                self.status = Status.RUNNING
                yield self
                return
            if node.status == Status.FAILURE:
                record_failure(
                    self.ctx,
                    self.name,
                    "guard_failed",
                    f"guard {self.active} ({self.guards[self.active].when.source})",
                )
                self.stop(Status.FAILURE)
                yield self
                return
            self.ctx.record("guard_done", self.name, guard=self.active)
            index = self.holding()
            if index is not None:
                # Re-armed: the mission stays suspended, the guard's do starts next tick.
                self.active = index
                self.ctx.record(
                    "guard_preempt", self.name, guard=index, when=self.guards[index].when.source
                )
                self.status = Status.RUNNING
                yield self
                return
            self.active = None
            resume_tree(self.root)
            self.ctx.record("guard_resume", self.name)
        self.current_child = self.root
        yield from self.root.tick()
        status = self.root.status
        if status == Status.RUNNING:
            self.status = status
        else:
            self.stop(status)
        yield self

    def stop(self, new_status: Status = Status.INVALID) -> None:
        self.stop_running_children()
        super().stop(new_status)
        if new_status == Status.INVALID:
            self.active = None
