"""Issue 19 (8, show part): eva show draws state machines with their states and
transitions, guards with their conditions, subtrees by name (text and --dot)."""

from __future__ import annotations

from tests.conftest import eva


def test_show_states_guards_and_subtrees() -> None:
    machine = eva("show", "missions/examples/counted_retries.yaml")
    assert machine.returncode == 0, machine.stderr
    assert "state_machine (StateMachine)  [initial attempt]" in machine.stdout
    assert "state decide (again -> attempt, give_up -> home): fallback" in machine.stdout
    guarded = eva("show", "missions/examples/guard_ask.yaml").stdout
    assert "guard 0 when battery < 0.15: return_to_dock" in guarded
    assert "mission: sequence (Sequence)" in guarded
    subtrees = eva("show", "missions/examples/params_subtrees.yaml").stdout
    assert subtrees.count("[use visit]") == 2
    assert "[include lib/inspect.yaml subtree look_at]" in subtrees
    dot = eva("show", "--dot", "missions/examples/counted_retries.yaml").stdout
    assert '[label="state home (success -> done)"]' in dot and "[initial attempt]" in dot
    dot = eva("show", "--dot", "missions/examples/params_subtrees.yaml").stdout
    assert "(SubtreeScope)\\n[use visit]" in dot
