"""Names and parameters: undefined $name, typed params, --param type checks."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import compile_text, fake_skills

from eva_missions.language.errors import MissionError


@pytest.fixture(autouse=True)
def _fakes():
    with fake_skills():
        yield


def test_undefined_ref_is_reported_at_its_position(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        compile_text(tmp_path, "mission: x\nroot:\n  fake_action: {value: $ghost}\n")
    d = info.value.diagnostics[0]
    assert (d.line, d.col, "'$ghost' is not defined" in d.message) == (3, 24, True)


@pytest.mark.parametrize(
    "root",
    [
        "  sequence: [{fake_action: {output: found}}, {fake_action: {value: $found}}]\n",
        "  sequence: [{fake_action: {value: $found}}, {set: {found: 1}}]\n",  # order-free
        "  fake_action: {value: [$battery, $last_failure, $robot.pose]}\n",
        "  for_each: {items: [1, 2], as: i, do: {fake_action: {value: $i}}}\n",
    ],
)
def test_defined_names_pass(tmp_path: Path, root: str) -> None:
    compile_text(tmp_path, f"mission: x\nroot:\n{root}")


def test_typed_params_defaults_and_overrides(tmp_path: Path) -> None:
    text = (
        "mission: x\nparams:\n  n: {type: int, default: 2, min: 1, max: 5, unit: count}\n"
        "  goal: [1, 2]\nroot: {fake_action: {ticks: $n}}\n"
    )
    assert compile_text(tmp_path, text).mission.params == {"n": 2, "goal": [1, 2]}
    assert compile_text(tmp_path, text, {"n": 4}).mission.params["n"] == 4
    with pytest.raises(MissionError, match=r"--param n: 'n' must be <= 5"):
        compile_text(tmp_path, text, {"n": 9})
    with pytest.raises(MissionError, match=r"--param n: 'n' must be an integer"):
        compile_text(tmp_path, text, {"n": "many"})
    with pytest.raises(MissionError, match="no parameter 'm'"):
        compile_text(tmp_path, text, {"m": 1})


@pytest.mark.parametrize(
    "param, message",
    [
        ("{type: widget}", "unknown type 'widget'"),
        ("{type: float, default: -1, min: 0}", "must be >= 0"),
        ("{type: int}", "needs parameter 'p'"),
    ],
)
def test_bad_params(tmp_path: Path, param: str, message: str) -> None:
    with pytest.raises(MissionError, match=message):
        compile_text(tmp_path, f"mission: x\nparams:\n  p: {param}\nroot: {{succeed: {{}}}}\n")


def test_all_errors_reported_sorted(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        compile_text(
            tmp_path,
            "mission: x\nroot:\n  sequence:\n    - fake_action: {x: 1}\n"
            "    - check: 'a +'\n    - fly: {}\n",
        )
    lines = [d.line for d in info.value.diagnostics]
    assert lines == [4, 5, 6]
