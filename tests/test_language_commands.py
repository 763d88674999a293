"""validate / show / skills / schema front ends (the CLI wires them)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from eva_missions.language.commands import (
    schema_command,
    show_command,
    skills_command,
    validate_command,
)
from eva_missions.language.schema import mission_schema

ROOT = Path(__file__).resolve().parent.parent


def test_validate_ok_and_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("mission: b\nroot:\n  fly: {}\n")
    assert validate_command([str(ROOT / "missions" / "goto.yaml")]) == 0
    assert validate_command([str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"{bad}:3:3: " + err[0].split(":3:3: ", 1)[1]] and "unknown node" in err[0]


def test_every_shipped_mission_validates() -> None:
    missions = sorted(str(p) for p in (ROOT / "missions").glob("*.yaml"))
    assert missions and validate_command(missions) == 0


def test_show_prints_tree_and_dot(capsys: pytest.CaptureFixture[str]) -> None:
    goto = str(ROOT / "missions" / "goto.yaml")
    assert show_command(goto) == 0
    assert "navigate" in capsys.readouterr().out
    assert show_command(goto, dot=True) == 0
    out = capsys.readouterr().out
    assert out.startswith("digraph mission {") and "n1 -> n0;" in out


def test_skills_table_lists_every_skill(capsys: pytest.CaptureFixture[str]) -> None:
    assert skills_command() == 0
    out = capsys.readouterr().out
    assert "follow_route" in out and "navigate" in out


def test_schema_covers_language_nodes_and_skills(capsys: pytest.CaptureFixture[str]) -> None:
    assert schema_command() == 0
    schema = json.loads(capsys.readouterr().out)
    node = schema["$defs"]["node"]
    kinds = {next(iter(v["required"])) for v in node["oneOf"]}  # exactly one type key
    assert {"state_machine", "for_each", "navigate", "follow_route"} <= kinds
    assert kinds <= set(node["properties"])
    assert mission_schema()["$defs"]["node"]["properties"]["navigate"]["required"] == ["goal"]
