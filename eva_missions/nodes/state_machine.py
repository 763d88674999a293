"""``state_machine``: one state's node runs at a time; its outcome picks the next state.

* On start the machine enters ``initial``. Entering a state clears the blackboard key
  ``outcome`` and records a ``state_enter`` event (the current state is also kept on the
  blackboard as ``<machine>.state``).
* Each tick ticks the current state's node. RUNNING -> the machine is RUNNING.
* When the node finishes, the outcome is the blackboard's ``outcome`` if the node wrote
  one that the state's ``on`` names, else ``success`` / ``failure`` from its status. An
  outcome so taken is used up: an enclosing machine (a subtree's machine inside a state)
  sees the inner machine's plain ``success`` or ``failure``. One the state does not map
  stays, for an enclosing machine's state to map.
* ``on[outcome]`` names the next state, ``done`` (machine SUCCESS) or ``abort`` (machine
  FAILURE). An outcome the state does not map: ``success`` -> ``done``, anything else ->
  ``abort``.
* One transition per tick: the next state's node is first ticked on the next tick (a
  loop of instantly-finishing states cannot spin inside one tick).
* Halted (stop INVALID) the machine forgets its state; suspended, it keeps it.
* A state entered by a transition starts afresh, a route in it at its first checkpoint.
* Aborting, the machine says why: an outcome its state's node wrote is the reason
  (``state_machine_abort``, with the state and outcome); a plain ``failure`` keeps the
  failure that came through, with the state and outcome added to ``last_failure``.
"""

from __future__ import annotations

from collections.abc import Iterator

import py_trees
from py_trees.common import Status

from eva_missions.nodes.base import LanguageComposite, record_failure

DONE, ABORT = "done", "abort"


class StateMachine(LanguageComposite):
    def __init__(
        self,
        name: str,
        initial: str,
        states: dict[str, py_trees.behaviour.Behaviour],
        transitions: dict[str, dict[str, str]],
    ) -> None:
        super().__init__(name, list(states.values()))
        self.initial = initial
        self.states = states
        self.transitions = transitions
        self.state: str | None = None

    def _enter(self, state: str) -> None:
        self.state = state
        self.current_child = self.states[state]
        self.ctx.blackboard.pop("outcome", None)
        self.ctx.blackboard[f"{self.name}.state"] = state
        self.ctx.record("state_enter", self.name, state=state)

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING or self.state is None:
            for child in self.children:
                if child.status != Status.INVALID:
                    child.stop(Status.INVALID)
            self.initialise()
            self._enter(self.initial)
        assert self.state is not None
        child = self.states[self.state]
        yield from child.tick()
        if child.status == Status.RUNNING:
            self.status = Status.RUNNING
            yield self
            return
        outcome = self._outcome(self.state, child.status)
        target = self.transitions[self.state].get(outcome, DONE if outcome == "success" else ABORT)
        self.ctx.record("state_exit", self.name, state=self.state, outcome=outcome, next=target)
        if target == ABORT:
            self._record_abort(outcome)
        if target in (DONE, ABORT):
            self.stop(Status.SUCCESS if target == DONE else Status.FAILURE)
        else:
            self._forget_progress(target)
            self._enter(target)
            self.status = Status.RUNNING
        yield self

    def _forget_progress(self, state: str) -> None:
        """A state entered by a transition starts afresh: a route in it starts again at its
        first checkpoint (``<node>.progress`` is what a suspended or journal-resumed route
        goes on from; the machine's first state keeps it, so ``--resume`` still works)."""
        for node in self.states[state].iterate():
            self.ctx.blackboard.pop(f"{node.name}.progress", None)

    def _record_abort(self, outcome: str) -> None:
        """Say why the machine failed: its state and the outcome that mapped to ``abort``.

        An outcome the state's node wrote (``hopeless``) is the reason itself
        (``state_machine_abort``), whatever a caught failure inside it left behind; after
        a plain ``failure`` the failure that came through the state keeps its reason, and
        the state and outcome are added to ``last_failure``.
        """
        previous = self.ctx.blackboard.get("last_failure")
        if outcome == "failure" and isinstance(previous, dict):
            self.ctx.blackboard["last_failure"] = {
                **previous,
                "machine": self.name,
                "state": self.state,
                "outcome": outcome,
            }
            return
        record_failure(
            self.ctx,
            self.name,
            "state_machine_abort",
            f"state '{self.state}' ended with outcome '{outcome}' -> abort",
        )
        failure = self.ctx.blackboard["last_failure"]
        failure.update({"machine": self.name, "state": self.state, "outcome": outcome})

    def _outcome(self, state: str, status: Status) -> str:
        written = self.ctx.blackboard.get("outcome")
        if isinstance(written, str) and written in self.transitions[state]:
            self.ctx.blackboard.pop("outcome", None)  # used up (module docstring)
            return written
        return "success" if status == Status.SUCCESS else "failure"

    def stop(self, new_status: Status = Status.INVALID) -> None:
        self.stop_running_children()
        super().stop(new_status)
        if new_status == Status.INVALID:
            self.state = None
