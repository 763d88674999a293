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


@pytest.mark.parametrize(
    "param, key, hint",
    [
        ("{type: float, defualt: 1.0}", "defualt", "did you mean 'default'?"),
        ("{tpye: float, default: 1.0}", "tpye", "did you mean 'type'?"),
        ("{type: pose, default: [0, 0], mn: 0}", "mn", "did you mean 'min'?"),
        ("{type: int, default: 1, flavour: x}", "flavour", "a typed parameter takes"),
    ],
)
def test_a_typed_parameter_with_a_misspelt_key_is_reported_at_the_key(
    tmp_path: Path, param: str, key: str, hint: str
) -> None:
    """Taken as a plain mapping, the entry would reach its first use as a dict (or never)."""
    with pytest.raises(MissionError) as info:
        compile_text(tmp_path, f"mission: x\nparams:\n  p: {param}\nroot: {{log: '{{p}}'}}\n")
    (d,) = info.value.diagnostics  # the entry is read as meant: no knock-on errors
    assert (d.line, d.col) == (3, len("  p: ") + param.index(key) + 1)
    assert f"parameter 'p': unknown key '{key}'" in d.message and hint in d.message


@pytest.mark.parametrize(
    "param", ["{type: box, size: [1, 1]}", "{kind: float, default: 1}", "{x: 1, y: 2}"]
)
def test_a_mapping_that_names_no_parameter_type_stays_a_plain_value(
    tmp_path: Path, param: str
) -> None:
    text = f"mission: x\nparams:\n  p: {param}\nroot: {{log: '{{p}}'}}\n"
    assert isinstance(compile_text(tmp_path, text).mission.params["p"], dict)


@pytest.mark.parametrize(
    "root, what",
    [
        ("  for_each: {items: [1, 2], as: p, do: {log: '{p}'}}\n", "'for_each' variable"),
        ("  set: {p: 3}\n", "variable"),
        ("  fake_action: {output: p}\n", "output"),
    ],
)
def test_a_variable_may_not_take_a_parameters_name(tmp_path: Path, root: str, what: str) -> None:
    """Parameters are substituted as the mission compiles: $p would mean the parameter."""
    with pytest.raises(MissionError) as info:
        compile_text(tmp_path, f"mission: x\nparams:\n  p: 1\nroot:\n{root}")
    (d,) = info.value.diagnostics
    assert d.line == 5 and f"{what} 'p' has the name of a parameter" in d.message


def test_all_errors_reported_sorted(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        compile_text(
            tmp_path,
            "mission: x\nroot:\n  sequence:\n    - fake_action: {x: 1}\n"
            "    - check: 'a +'\n    - fly: {}\n",
        )
    lines = [d.line for d in info.value.diagnostics]
    assert lines == [4, 5, 6]


def test_a_description_must_be_text(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="'description' must be text"):
        compile_text(tmp_path, "mission: x\ndescription: [not, text]\nroot: {succeed: {}}\n")
    text = "mission: x\ndescription: |\n  Two\n  lines.\nroot: {succeed: {}}\n"
    assert compile_text(tmp_path, text).mission.description == "Two\nlines.\n"
