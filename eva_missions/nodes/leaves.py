"""Leaves of the language: succeed, fail, running, wait, log, set, check.

``wait`` counts backend (sim) seconds from ``ctx.now()``, minus time spent suspended;
``log`` renders a template and records a ``log`` event; ``set`` writes blackboard
variables (``$refs`` resolved when it runs); ``check`` evaluates a condition expression:
truthy -> SUCCESS, falsy or an evaluation error -> FAILURE (reason ``check_failed`` or
``check_error``).
"""

from __future__ import annotations

from typing import Any

from py_trees.common import Status

from eva_missions.language.expressions import Expression, ExpressionError, Template
from eva_missions.language.values import ResolveError, resolve
from eva_missions.nodes.base import LanguageLeaf, record_failure, scope_of
from eva_missions.nodes.suspend import SuspendClock


class Succeed(LanguageLeaf):
    def update(self) -> Status:
        return Status.SUCCESS


class Running(LanguageLeaf):
    def update(self) -> Status:
        return Status.RUNNING


class Fail(LanguageLeaf):
    def __init__(self, name: str, reason: str = "failed") -> None:
        super().__init__(name)
        self.reason = reason

    def update(self) -> Status:
        record_failure(self.ctx, self.name, self.reason)
        return Status.FAILURE


class Wait(LanguageLeaf):
    """RUNNING until ``seconds`` of backend time have passed.

    Suspended (pause, guard, takeover) it keeps its progress: time spent suspended does
    not count. Halted any other way (a higher branch), it starts afresh next time.
    """

    def __init__(self, name: str, seconds: float) -> None:
        super().__init__(name)
        self.seconds = seconds
        self.started = 0.0
        self.clock = SuspendClock()
        self._keep = False  # resumed after a suspension: keep the progress

    def initialise(self) -> None:
        if self._keep:
            self._keep = False
        elif self.clock.suspended_at is not None:  # resumed without resume_tree
            self.started += self.clock.resume(self.ctx.now())
        else:
            self.started = self.ctx.now()

    def update(self) -> Status:
        elapsed = self.ctx.now() - self.started
        self.feedback_message = f"{elapsed:.1f}/{self.seconds:g} s"
        return Status.SUCCESS if elapsed >= self.seconds - 1e-9 else Status.RUNNING

    def on_suspend(self) -> None:
        if self.status == Status.RUNNING:
            self.clock.suspend(self.ctx.now())

    def on_resume(self) -> None:
        if self.clock.suspended_at is not None:
            self.started += self.clock.resume(self.ctx.now())
            self._keep = True


class Log(LanguageLeaf):
    """Render ``template`` and record a ``log`` event; always SUCCESS."""

    def __init__(
        self,
        name: str,
        template: Template,
        level: str = "info",
        bindings: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(name)
        self.template = template
        self.level = level
        self.bindings = bindings or {}

    def update(self) -> Status:
        try:
            message = self.template.render(scope_of(self.ctx, self.bindings))
        except (ExpressionError, ResolveError) as exc:
            message = f"{self.template.source} [cannot render: {exc}]"
        self.feedback_message = message
        self.ctx.record("log", self.name, level=self.level, message=message)
        sink = getattr(self.ctx, "log_sink", None)  # eva run: the terminal (stdout)
        if sink is not None:
            sink(self.ctx.now(), self.level, self.name, message)
        return Status.SUCCESS


class SetVars(LanguageLeaf):
    """Write ``values`` (``$refs`` resolved now) to the blackboard; SUCCESS."""

    def __init__(self, name: str, values: dict[str, Any]) -> None:
        super().__init__(name)
        self.values = values

    def update(self) -> Status:
        try:
            resolved = resolve(self.values, scope_of(self.ctx, None))
        except (ResolveError, ExpressionError) as exc:
            record_failure(self.ctx, self.name, "invalid_argument", str(exc))
            return Status.FAILURE
        self.ctx.blackboard.update(resolved)
        self.ctx.record("set", self.name, **{k: _short(v) for k, v in resolved.items()})
        return Status.SUCCESS


class Check(LanguageLeaf):
    """SUCCESS when ``expression`` is truthy, else FAILURE."""

    def __init__(
        self, name: str, expression: Expression, bindings: dict[str, Any] | None = None
    ) -> None:
        super().__init__(name)
        self.expression = expression
        self.bindings = bindings or {}

    def update(self) -> Status:
        try:
            value = self.expression.evaluate(scope_of(self.ctx, self.bindings))
        except (ExpressionError, ResolveError) as exc:
            record_failure(self.ctx, self.name, "check_error", str(exc))
            return Status.FAILURE
        if value:
            return Status.SUCCESS
        record_failure(self.ctx, self.name, "check_failed", self.expression.source)
        return Status.FAILURE


def _short(value: Any) -> Any:
    text = repr(value)
    return value if len(text) <= 80 else text[:77] + "..."
