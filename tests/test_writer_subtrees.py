"""Issue 19 (8, includes): a library (subtrees only) is included without a dummy root,
and an included subtree's file parameters can be set from the including file."""

from __future__ import annotations

from pathlib import Path

import pytest
from node_doubles import Runner, compile_text
from py_trees.common import Status

from eva_missions.language.errors import MissionError

LIBRARY = """mission: lib
params:
  greeting: {type: str}
subtrees:
  hello:
    params: {who: {type: str}}
    root: {log: "{greeting} {who}"}
"""


def test_library_parameters_set_with_with(tmp_path: Path) -> None:
    (tmp_path / "lib.yaml").write_text(LIBRARY)
    r = Runner(
        compile_text(
            tmp_path,
            "mission: m\nroot:\n  include: {file: lib.yaml, "
            "subtree: hello}\n  with: {who: you, greeting: hi}\n",
        )
    )
    assert r.run() == Status.SUCCESS
    assert r.events("log")[0]["detail"]["message"] == "hi you"


def test_library_parameter_missing_or_misspelt(tmp_path: Path) -> None:
    (tmp_path / "lib.yaml").write_text(LIBRARY)
    with pytest.raises(MissionError) as info:
        compile_text(
            tmp_path,
            "mission: m\nroot:\n  include: {file: lib.yaml, "
            "subtree: hello}\n  with: {who: you, greting: hi}\n",
        )
    messages = [d.message for d in info.value.diagnostics]
    assert any("needs parameter 'greeting'" in m for m in messages), messages
    assert any("no parameter 'greting'" in m for m in messages), messages
