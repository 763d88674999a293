"""Suspend and resume a tree in place: the one mechanism behind pause, guards and teleop.

``suspend_tree(root)`` stops only the RUNNING *leaves* (``stop(INVALID)``: skills cancel
their backend goals, so the robot stops) and leaves every composite and decorator as it
was, still RUNNING with its memory (a sequence's current child, a retry's count, a state
machine's state, a for_each's index). Ticking the root again therefore continues where it
was: the halted leaf is initialised afresh and, for a ``follow_route``, picks up its
checkpoint index from the blackboard. ``resume_tree(root)`` calls the ``on_resume`` hooks
so that sim-time measures (``timeout``, ``wait``, ``delay``, operator question timeouts)
do not count the time spent suspended. Both are idempotent.
"""

from __future__ import annotations

import py_trees
from py_trees.common import Status


def suspend_tree(root: py_trees.behaviour.Behaviour) -> list[py_trees.behaviour.Behaviour]:
    """Halt the running leaves under ``root`` (goals cancelled), keep composite memory.

    Returns the leaves that were halted. Nodes with an ``on_suspend()`` hook have it
    called first (before their leaves stop).
    """
    halted: list[py_trees.behaviour.Behaviour] = []
    for node in list(root.iterate()):
        hook = getattr(node, "on_suspend", None)
        if hook is not None:
            hook()
    for node in list(root.iterate()):
        if not node.children and node.status == Status.RUNNING:
            node.stop(Status.INVALID)
            halted.append(node)
    return halted


def resume_tree(root: py_trees.behaviour.Behaviour) -> None:
    """Tell the nodes under ``root`` that the suspension ended (the next tick continues)."""
    for node in root.iterate():
        hook = getattr(node, "on_resume", None)
        if hook is not None:
            hook()


class SuspendClock:
    """Sim-time bookkeeping for nodes that measure durations: time spent suspended is
    added to ``shift`` so that ``elapsed = now - start - shift`` excludes it."""

    def __init__(self) -> None:
        self.suspended_at: float | None = None

    def suspend(self, now: float) -> None:
        if self.suspended_at is None:
            self.suspended_at = now

    def resume(self, now: float) -> float:
        """Seconds spent suspended (0 when not suspended)."""
        if self.suspended_at is None:
            return 0.0
        spent, self.suspended_at = now - self.suspended_at, None
        return max(spent, 0.0)
