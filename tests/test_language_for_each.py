"""for_each: run-time iteration over a blackboard list, fresh child per item."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text, fake_skills
from py_trees.common import Status

from eva_missions.language.errors import MissionError


@pytest.fixture(autouse=True)
def _fakes():
    with fake_skills():
        yield


MISSION = """
mission: fe
root:
  sequence:
    - fake_action: {value: VALUE, output: found}
    - for_each:
        items: $found
        as: item
        do:
          sequence:
            - log: "item {item}"
            - fake_action: {ticks: 2}
"""


def test_iterates_items_and_reinitialises_child(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, MISSION.replace("VALUE", "[a, b, c]")))
    assert r.run() == Status.SUCCESS
    assert [e["detail"]["message"] for e in r.events("log")] == ["item a", "item b", "item c"]
    assert r.ctx.blackboard["fake_action_2.starts"] == 3


def test_empty_list_is_success_without_ticking_child(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, MISSION.replace("VALUE", "[]")))
    assert r.run() == Status.SUCCESS
    assert "fake_action_2.starts" not in r.ctx.blackboard


def test_not_a_list_at_run_time_fails(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, MISSION.replace("VALUE", "7")))
    assert r.run() == Status.FAILURE
    assert r.ctx.blackboard["last_failure"]["reason"] == "invalid_argument"


def test_undefined_items_variable_is_a_validation_error(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match=r"'\$nothing' is not defined"):
        compile_text(
            tmp_path, "mission: x\nroot:\n  for_each: {items: $nothing, as: i, do: {succeed: {}}}\n"
        )
