"""Decorators of the language; every duration is backend (sim) time from ``ctx.now()``.

* ``retry`` (py_trees Retry): a failure of the child is retried ``times`` more times.
* ``repeat`` (py_trees Repeat): the child must succeed ``times`` times; a failure fails.
* ``invert`` / ``force_success`` / ``force_failure``: py_trees Inverter /
  FailureIsSuccess / SuccessIsFailure (RUNNING passes through).
* ``once`` (py_trees OneShot): the child runs to completion once, then its final
  status is returned without ticking it.
* ``timeout``: FAILURE (reason ``timeout``) when the child is still RUNNING after
  ``seconds``; time spent suspended does not count.
* ``delay``: RUNNING for ``seconds`` before the child is first ticked.
* ``rate``: the child is ticked at most once per ``period`` seconds; between, the
  decorator returns RUNNING.
"""

from __future__ import annotations

from collections.abc import Iterator

import py_trees
from py_trees.common import Status

from eva_missions.nodes.base import ContextMixin, LanguageDecorator, record_failure, tick_child
from eva_missions.nodes.suspend import SuspendClock

Behaviour = py_trees.behaviour.Behaviour


def retry(name: str, child: Behaviour, times: int) -> Behaviour:
    """``times`` retries after the first failure (``times + 1`` attempts in all)."""
    return py_trees.decorators.Retry(name=name, child=child, num_failures=times + 1)


def repeat(name: str, child: Behaviour, times: int) -> Behaviour:
    """Succeed after ``times`` successes of the child (-1: forever)."""
    return py_trees.decorators.Repeat(name=name, child=child, num_success=times)


def invert(name: str, child: Behaviour) -> Behaviour:
    return py_trees.decorators.Inverter(name=name, child=child)


def force_success(name: str, child: Behaviour) -> Behaviour:
    return py_trees.decorators.FailureIsSuccess(name=name, child=child)


def force_failure(name: str, child: Behaviour) -> Behaviour:
    return py_trees.decorators.SuccessIsFailure(name=name, child=child)


def once(name: str, child: Behaviour, on_failure_too: bool = True) -> Behaviour:
    policy = (
        py_trees.common.OneShotPolicy.ON_COMPLETION
        if on_failure_too
        else py_trees.common.OneShotPolicy.ON_SUCCESSFUL_COMPLETION
    )
    return py_trees.decorators.OneShot(name=name, child=child, policy=policy)


class _Timed(LanguageDecorator):
    """A decorator that measures sim time since it started, excluding suspensions."""

    def __init__(self, name: str, child: Behaviour, seconds: float) -> None:
        super().__init__(name, child)
        self.seconds = seconds
        self.started = 0.0
        self.clock = SuspendClock()

    def initialise(self) -> None:
        self.started = self.ctx.now()
        self.clock = SuspendClock()

    def elapsed(self) -> float:
        self.started += self.clock.resume(self.ctx.now())
        return self.ctx.now() - self.started

    def on_suspend(self) -> None:
        if self.status == Status.RUNNING:
            self.clock.suspend(self.ctx.now())

    def on_resume(self) -> None:
        self.started += self.clock.resume(self.ctx.now())


class Timeout(_Timed):
    def update(self) -> Status:
        status = self.decorated.status
        if status != Status.RUNNING:
            return status
        if self.elapsed() >= self.seconds - 1e-9:
            self.decorated.stop(Status.INVALID)  # cancels the child's goals
            record_failure(self.ctx, self.name, "timeout", f"no result within {self.seconds:g} s")
            return Status.FAILURE
        return Status.RUNNING


class Delay(_Timed):
    """The child is not ticked until ``seconds`` have passed since the delay started."""

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
        if self.elapsed() < self.seconds - 1e-9:
            self.status = Status.RUNNING
            yield self
            return
        yield from tick_child(self)

    def update(self) -> Status:  # not used: tick is overridden
        return self.decorated.status


class Rate(ContextMixin, py_trees.decorators.Decorator):
    """Tick the child at most once per ``period`` sim seconds; RUNNING in between."""

    def __init__(self, name: str, child: Behaviour, period: float) -> None:
        py_trees.decorators.Decorator.__init__(self, name=name, child=child)
        self._init_context()
        self.period = period
        self.last: float | None = None

    def initialise(self) -> None:
        self.last = None

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
        now = self.ctx.now()
        if self.last is not None and now - self.last < self.period - 1e-9:
            self.status = Status.RUNNING
            yield self
            return
        self.last = now
        yield from tick_child(self)

    def update(self) -> Status:  # not used: tick is overridden
        return self.decorated.status
