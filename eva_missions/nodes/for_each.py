"""``for_each``: run the child once per item of a list read when the loop starts.

``items`` (a ``$var`` reference, resolved against the blackboard and parameters when the
loop starts, or a literal list) must be a list, else FAILURE (reason
``invalid_argument``). An empty list is SUCCESS at once, without ticking the child. For
item ``i`` the blackboard variable ``as`` is set to the item and the child is ticked;
when it succeeds the loop moves to the next item, whose run (a fresh initialisation of
the child) starts on the next tick. A failing child fails the loop. The loop's index is
kept across a suspension.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import py_trees
from py_trees.common import Status

from eva_missions.language.values import ResolveError, resolve
from eva_missions.nodes.base import LanguageDecorator, record_failure, scope_of


class ForEach(LanguageDecorator):
    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        items: Any,
        var: str,
        bindings: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(name, child)
        self.items_source = items
        self.var = var
        self.bindings = bindings or {}
        self.items: list[Any] = []
        self.index = 0
        self.problem: str | None = None

    def initialise(self) -> None:
        self.index, self.problem, self.items = 0, None, []
        try:
            items = resolve(self.items_source, scope_of(self.ctx, self.bindings))
        except ResolveError as exc:
            self.problem = str(exc)
            return
        if not isinstance(items, list):
            self.problem = f"for_each items must be a list, got {type(items).__name__}"
            return
        self.items = items

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
        if self.problem is not None:
            record_failure(self.ctx, self.name, "invalid_argument", self.problem)
            self.stop(Status.FAILURE)
            yield self
            return
        if self.index >= len(self.items):
            self.stop(Status.SUCCESS)
            yield self
            return
        self.ctx.blackboard[self.var] = self.items[self.index]
        self.feedback_message = f"item {self.index + 1}/{len(self.items)}"
        yield from self.decorated.tick()
        status = self.decorated.status
        if status == Status.SUCCESS:
            self.index += 1
            if self.index >= len(self.items):
                self.stop(Status.SUCCESS)
                yield self
                return
            status = Status.RUNNING
        if status == Status.FAILURE:
            self.stop(Status.FAILURE)
        else:
            self.status = status
        yield self

    def update(self) -> Status:  # not used: tick is overridden
        return self.status
