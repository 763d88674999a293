"""A subtree's own blackboard scope, like BehaviorTree.CPP's subtree port remapping.

While a used subtree runs, the blackboard its nodes see is a ``ScopedBoard``:

* a variable the subtree writes (a skill's ``output:``, ``set``, ``for_each``'s ``as``)
  is its own: it starts unset each time the subtree starts, the caller never sees it,
  and two uses of one subtree do not overwrite each other's;
* a declared output (``outputs: [name, ...]`` in the subtree) is written through to the
  caller, under the name the ``use`` maps it to (``outputs: {name: caller_name}``) or its
  own name;
* the caller's variables the subtree's parameters are bound to (``with: {p: $var}``) are
  read from the caller, live; no other caller variable is visible;
* the robot's state, the failure bookkeeping (``last_failure``, ``outcome``, ``answer``)
  and node-scoped keys (``<node>.reason``, ``<node>.progress``: node names are unique)
  are shared with the whole mission, read and write.

The compiler checks the visibility rule statically (a subtree that reads a variable it
is not given is an error at that place); this node enforces it at run time.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, MutableMapping
from typing import Any

import py_trees
from py_trees.common import Status

from eva_missions.context import RESERVED_NAMES
from eva_missions.nodes.base import LanguageDecorator, tick_child

SHARED_NAMES = RESERVED_NAMES | {"last_failure", "outcome", "answer"}


def is_shared(name: str) -> bool:
    """A name every scope reads and writes in the mission's own blackboard."""
    return name in SHARED_NAMES or "." in name


class ScopedBoard(MutableMapping[str, Any]):
    """The blackboard inside one running subtree (see the module's rules)."""

    def __init__(
        self,
        outer: MutableMapping[str, Any],
        outputs: Mapping[str, str],
        imports: frozenset[str],
    ) -> None:
        self.outer = outer
        self.outputs = dict(outputs)  # declared name -> the caller's name
        self.imports = imports
        self.local: dict[str, Any] = {}

    def _outer_name(self, key: str) -> str | None:
        """Where ``key`` lives in the caller, or None when it is the subtree's own."""
        if key in self.outputs:
            return self.outputs[key]
        if is_shared(key) or key in self.imports:
            return key
        return None

    def __getitem__(self, key: str) -> Any:
        if key in self.local:
            return self.local[key]
        name = self._outer_name(key)
        if name is None:
            raise KeyError(key)
        return self.outer[name]

    def __setitem__(self, key: str, value: Any) -> None:
        name = self._outer_name(key)
        if name is None or (key in self.imports and key not in self.outputs and not is_shared(key)):
            self.local[key] = value  # a parameter's variable is read-only: shadowed
        else:
            self.outer[name] = value

    def __delitem__(self, key: str) -> None:
        if key in self.local:
            del self.local[key]
            return
        name = self._outer_name(key)
        if name is None or (key in self.imports and key not in self.outputs):
            raise KeyError(key)
        del self.outer[name]

    def __iter__(self) -> Iterator[str]:
        seen = set(self.local)
        yield from self.local
        for key in [*self.outputs, *self.imports]:
            name = self._outer_name(key)
            if key not in seen and name is not None and name in self.outer:
                seen.add(key)
                yield key
        for key in list(self.outer):
            if key not in seen and is_shared(key):
                yield key

    def __len__(self) -> int:
        return sum(1 for _ in self)


class SubtreeScope(LanguageDecorator):
    """Runs a used subtree's root inside its own ``ScopedBoard`` (fresh at each start)."""

    def __init__(
        self,
        name: str,
        child: py_trees.behaviour.Behaviour,
        outputs: Mapping[str, str],
        imports: frozenset[str],
    ) -> None:
        super().__init__(name, child)
        self.outputs = dict(outputs)
        self.imports = imports
        self.board: ScopedBoard | None = None

    def _enter(self) -> MutableMapping[str, Any] | None:
        """Make this scope the context's blackboard; the one it replaced (None when it
        was already this scope: ``stop`` called from inside ``tick``)."""
        current = self.ctx.blackboard
        if self.board is not None and current is self.board:
            return None
        if self.board is None or self.board.outer is not current:
            self.board = ScopedBoard(current, self.outputs, self.imports)
        self.ctx.blackboard = self.board
        return current

    def _leave(self, outer: MutableMapping[str, Any] | None) -> None:
        if outer is not None:
            self.ctx.blackboard = outer

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        outer = self._enter()
        try:
            if self.status != Status.RUNNING and self.board is not None:
                self.board.local.clear()  # a fresh run: the last run's variables are gone
            yield from tick_child(self)
        finally:
            self._leave(outer)

    def stop(self, new_status: Status = Status.INVALID) -> None:
        # Halting runs the subtree's terminate hooks (skills save progress there): they
        # write in the subtree's scope too.
        outer = self._enter()
        try:
            super().stop(new_status)
        finally:
            self._leave(outer)

    def update(self) -> Status:  # not used: tick is overridden
        return self.decorated.status
