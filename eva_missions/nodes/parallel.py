"""``parallel``: tick every unfinished child each tick; succeed when ``n`` have succeeded.

Policies: ``all`` (n = number of children), ``one`` (n = 1), ``{n: N}``, and
``{n: N, failures: F}``. A child that finished (SUCCESS or FAILURE) is not ticked again
in this run (synchronised). The parallel fails once ``F`` children have failed; by
default F = M - n + 1, as soon as success has become impossible. A smaller F is for a
child that never ends by itself beside the ones that decide (a detector logged all the
way): without it their failure would leave the parallel running for ever. When it
finishes, children still RUNNING are halted.
"""

from __future__ import annotations

from collections.abc import Iterator

import py_trees
from py_trees.common import Status

from eva_missions.nodes.base import LanguageComposite, restart


class Parallel(LanguageComposite):
    def __init__(
        self,
        name: str,
        children: list[py_trees.behaviour.Behaviour],
        n: int,
        failures: int | None = None,
    ) -> None:
        super().__init__(name, children)
        self.n = n
        self.failures = len(children) - n + 1 if failures is None else failures

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            restart(self)
        for child in self.children:
            if child.status in (Status.SUCCESS, Status.FAILURE):
                continue
            yield from child.tick()
        successes = sum(c.status == Status.SUCCESS for c in self.children)
        failures = sum(c.status == Status.FAILURE for c in self.children)
        self.feedback_message = f"{successes}/{self.n} succeeded, {failures} failed"
        if successes >= self.n:
            new_status = Status.SUCCESS
        elif failures >= self.failures:
            new_status = Status.FAILURE
        else:
            self.status = Status.RUNNING
            yield self
            return
        self.stop_running_children()
        self.stop(new_status)
        yield self
