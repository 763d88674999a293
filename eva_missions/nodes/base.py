"""Shared plumbing of language nodes: the mission context and the evaluation scope."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import py_trees
from py_trees.common import Status

from eva_missions.context import MissionContext
from eva_missions.language.values import ResolveError, resolve
from eva_missions.operator import OperatorChannel

BUILTIN_DEFAULTS: dict[str, Any] = {"last_failure": None, "outcome": None}


def bind_context(node: Any, kwargs: dict[str, Any]) -> None:
    """Store ``kwargs['context']`` as ``node.ctx``; make sure it has an operator channel."""
    context = kwargs.get("context")
    if isinstance(context, MissionContext):
        node.ctx = context
    ensure_operator(node.ctx)


def ensure_operator(ctx: MissionContext) -> OperatorChannel:
    if ctx.operator is None:
        ctx.operator = OperatorChannel()
    return ctx.operator


def scope_of(ctx: MissionContext, bindings: dict[str, Any] | None) -> dict[str, Any]:
    """``ctx.scope()`` plus built-in defaults plus the node's compile-time bindings.

    Bindings map parameter names (mission or subtree) to their values; a value may hold
    ``Ref``s to blackboard variables, resolved here against the context's scope.
    """
    scope = {**BUILTIN_DEFAULTS, **ctx.scope()}
    if bindings:
        scope.update(resolve(bindings, scope))
    return scope


def record_failure(ctx: MissionContext, node: str, reason: str, detail: str = "") -> None:
    """Write a failure like a skill does (``<node>.reason``, ``last_failure``, an event)."""
    ctx.blackboard[f"{node}.reason"] = reason
    ctx.blackboard["last_failure"] = {
        "node": node,
        "skill": None,
        "reason": reason,
        "detail": detail,
    }
    ctx.record("node_failure", node, reason=reason, message=detail)


class ContextMixin:
    """Gives a py_trees node ``self.ctx`` (a bare context until ``setup(context=...)``)."""

    _ctx: MissionContext | None = None

    @property
    def ctx(self) -> MissionContext:
        # Made on first use: compiling a 1000-node tree should not build 1000 contexts
        # that setup(context=...) replaces anyway.
        if self._ctx is None:
            self._ctx = MissionContext()
        return self._ctx

    @ctx.setter
    def ctx(self, value: MissionContext) -> None:
        self._ctx = value

    def _init_context(self) -> None:
        self._ctx = None

    def setup(self, **kwargs: Any) -> None:
        bind_context(self, kwargs)


class LanguageLeaf(ContextMixin, py_trees.behaviour.Behaviour):
    """Base of the language's leaves."""

    def __init__(self, name: str) -> None:
        py_trees.behaviour.Behaviour.__init__(self, name=name)
        self._init_context()


class LanguageDecorator(ContextMixin, py_trees.decorators.Decorator):
    """Base of the language's decorators (one child)."""

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour) -> None:
        py_trees.decorators.Decorator.__init__(self, name=name, child=child)
        self._init_context()


class LanguageComposite(ContextMixin, py_trees.composites.Composite):
    """Base of the language's composites."""

    def __init__(self, name: str, children: list[py_trees.behaviour.Behaviour]) -> None:
        py_trees.composites.Composite.__init__(self, name=name, children=children)
        self._init_context()

    def stop_running_children(self) -> None:
        for child in self.children:
            if child.status == py_trees.common.Status.RUNNING:
                child.stop(py_trees.common.Status.INVALID)


__all__ = [
    "ContextMixin",
    "LanguageComposite",
    "LanguageDecorator",
    "LanguageLeaf",
    "ResolveError",
    "bind_context",
    "ensure_operator",
    "record_failure",
    "scope_of",
]


def tick_child(node: py_trees.decorators.Decorator) -> Iterator[py_trees.behaviour.Behaviour]:
    """Tick a decorator's child and take on its status, stopping when it has finished:
    the tail of every decorator here that overrides ``tick`` to wait or hold first."""
    yield from node.decorated.tick()
    status = node.decorated.status
    if status != Status.RUNNING:
        node.stop(status)
    node.status = status
    yield node


def restart(node: py_trees.behaviour.Behaviour) -> None:
    """A composite ticked afresh: children left over from its last run are stopped first."""
    for child in node.children:
        if child.status != Status.INVALID:
            child.stop(Status.INVALID)
    node.initialise()
