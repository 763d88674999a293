"""use (subtrees with their own params) and include (other files, cycles rejected)."""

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


SNAP = """
mission: s
params:
  radius: 2.5
  label: mission
subtrees:
  snap:
    params: {target: {type: obstacle}, label: {type: str, default: sub}}
    outputs: [last]
    root:
      sequence:
        - log: "{label} {target.id} r={radius}"
        - set: {last: $target.id}
root:
  sequence:
    - fake_action: {value: [{id: 1, x: 0, y: 0}, {id: 2, x: 1, y: 1}], output: obstacles}
    - for_each: {items: $obstacles, as: obstacle, do: {use: snap, with: {target: $obstacle}}}
"""


def test_subtree_params_shadow_mission_params_and_bind_blackboard_refs(tmp_path: Path) -> None:
    r = Runner(compile_text(tmp_path, SNAP))
    assert r.run() == Status.SUCCESS
    assert [e["detail"]["message"] for e in r.events("log")] == ["sub 1 r=2.5", "sub 2 r=2.5"]
    assert r.ctx.blackboard["last"] == 2


@pytest.mark.parametrize(
    "change, message",
    [
        (
            "with: {target: $obstacle}",
            "with: {target: $obstacle, colour: red}",
        ),
        ("with: {target: $obstacle}", "with: {target: 3}"),
        ("with: {target: $obstacle}", ""),
        ("use: snap", "use: snip"),
    ],
)
def test_bad_uses(tmp_path: Path, change: str, message: str) -> None:
    expected = {
        "with: {target: $obstacle, colour: red}": "has no parameter 'colour'",
        "with: {target: 3}": "must be a point",
        "": "needs parameter 'target'",
        "use: snip": "unknown subtree 'snip'",
    }[message]
    with pytest.raises(MissionError, match=expected):
        compile_text(tmp_path, SNAP.replace(change, message).replace(", }", "}"))


def test_subtree_cycle_is_rejected(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="subtree cycle: a -> b -> a"):
        compile_text(
            tmp_path,
            "mission: c\nsubtrees:\n  a: {root: {use: b}}\n  b: {root: {use: a}}\nroot: {use: a}\n",
        )


def test_include_uses_the_other_files_root_with_params(tmp_path: Path) -> None:
    (tmp_path / "lib").mkdir()
    (tmp_path / "lib" / "part.yaml").write_text(
        "mission: part\nparams: {n: {type: int, default: 1}}\n"
        "subtrees:\n  hello: {root: {log: 'hello {n}'}}\n"
        "root: {repeat: {times: $n, do: {fake_action: {}}}}\n"
    )
    r = Runner(
        compile_text(
            tmp_path,
            "mission: m\nroot:\n  sequence:\n"
            "    - include: lib/part.yaml\n      with: {n: 3}\n"
            "    - include: {file: lib/part.yaml, subtree: hello}\n",
        )
    )
    assert r.run() == Status.SUCCESS
    assert r.ctx.blackboard["fake_action.starts"] == 3
    assert r.events("log")[0]["detail"]["message"] == "hello 1"


def test_include_cycle_names_the_chain(tmp_path: Path) -> None:
    (tmp_path / "a.yaml").write_text("mission: a\nroot: {include: b.yaml}\n")
    (tmp_path / "b.yaml").write_text("mission: b\nroot: {include: a.yaml}\n")
    with pytest.raises(MissionError, match=r"include cycle: a.yaml -> b.yaml -> a.yaml"):
        compile_text(tmp_path, "mission: a\nroot: {include: b.yaml}\n", name="a.yaml")


def test_including_a_subtree_of_the_very_same_file_says_use_it(tmp_path: Path) -> None:
    text = (
        "mission: a\nsubtrees:\n  helper: {root: {succeed: {}}}\n"
        "root: {include: {file: a.yaml, subtree: helper}}\n"
    )
    with pytest.raises(MissionError, match=r"'include' of this very file: .* 'use: helper'"):
        compile_text(tmp_path, text, name="a.yaml")


def test_errors_in_included_file_point_into_it(tmp_path: Path) -> None:
    (tmp_path / "bad.yaml").write_text("mission: bad\nroot:\n  fly: {}\n")
    with pytest.raises(MissionError) as info:
        compile_text(tmp_path, "mission: m\nroot: {include: bad.yaml}\n")
    d = info.value.diagnostics[0]
    assert d.file.endswith("bad.yaml") and (d.line, d.col) == (3, 3)
