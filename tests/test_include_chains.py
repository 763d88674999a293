"""Diagnostics inside included files carry the include chain, starting at the line of
the file the user named (as compilers write "in file included from a.yaml:4:16")."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from eva_missions.language.compiler import compile_mission
from eva_missions.language.errors import MissionError, Site

HERE = "in the file included here: "


def _write(folder: Path, **files: str) -> None:
    for name, text in files.items():
        (folder / f"{name}.yaml").write_text(text)


def _errors(path: Path) -> list[str]:
    with pytest.raises(MissionError) as caught:
        compile_mission(path)
    return [str(d) for d in caught.value.diagnostics]


def test_include_cycle_starts_in_the_named_file(tmp_path: Path) -> None:
    _write(
        tmp_path,
        a="mission: a\nroot:\n  sequence:\n    - include: b.yaml\n",
        b="mission: b\nroot:\n  sequence:\n    - succeed: {}\n    - include: a.yaml\n",
    )
    a = tmp_path / "a.yaml"
    (line,) = _errors(a)
    assert line.startswith(f"{a}:4:16: {HERE}")
    assert line.endswith("b.yaml:5:16: include cycle: a.yaml -> b.yaml -> a.yaml")


def test_two_levels_of_includes_show_both_sites(tmp_path: Path) -> None:
    _write(
        tmp_path,
        a="mission: a\nroot:\n  include: b.yaml\n",
        b="mission: b\nroot:\n  sequence:\n    - include: c.yaml\n",
        c="mission: c\nroot:\n  sequence:\n    - bogus_skill: {}\n",
    )
    a = tmp_path / "a.yaml"
    (line,) = _errors(a)
    b, c = tmp_path / "b.yaml", tmp_path / "c.yaml"
    assert line.startswith(f"{a}:3:12: {HERE}{b}:4:16: {HERE}{c}:4:7: unknown node 'bogus_skill'")


def test_problems_found_after_the_include_keep_its_chain(tmp_path: Path) -> None:
    # Undefined names are checked once the whole mission is built, after the include
    # has closed; the chain is the one open where the name was used.
    _write(
        tmp_path,
        a="mission: a\nroot:\n  sequence:\n    - log: '{undefined_a}'\n    - include: b.yaml\n",
        b="mission: b\nroot: {log: '{undefined_b}'}\n",
    )
    a = tmp_path / "a.yaml"
    lines = _errors(a)
    assert len(lines) == 2
    assert lines[0].startswith(f"{a}:4:14: unknown name 'undefined_a'")  # no chain: own file
    assert lines[1].startswith(
        f"{a}:5:16: {HERE}{tmp_path / 'b.yaml'}:2:15: unknown name 'undefined_b'"
    )


def test_a_yaml_error_in_an_included_file_has_the_chain(tmp_path: Path) -> None:
    _write(tmp_path, a="mission: a\nroot:\n  include: b.yaml\n", b="mission: b\nroot: [unclosed\n")
    a = tmp_path / "a.yaml"
    (line,) = _errors(a)
    assert line.startswith(f"{a}:3:12: {HERE}")
    assert "b.yaml:" in line


def test_the_diagnostic_keeps_both_places(tmp_path: Path) -> None:
    _write(tmp_path, a="mission: a\nroot:\n  include: b.yaml\n", b="mission: b\nroot: {nope: {}}\n")
    with pytest.raises(MissionError) as caught:
        compile_mission(tmp_path / "a.yaml")
    (diagnostic,) = caught.value.diagnostics
    assert diagnostic.origin == Site(str(tmp_path / "a.yaml"), 3, 12)
    assert (Path(diagnostic.file).name, diagnostic.line, diagnostic.col) == ("b.yaml", 2, 8)


def test_eva_validate_prints_the_chain_on_one_line(tmp_path: Path) -> None:
    _write(
        tmp_path,
        a="mission: a\nroot:\n  sequence:\n    - include: b.yaml\n",
        b="mission: b\nroot:\n  sequence:\n    - include: a.yaml\n",
    )
    result = subprocess.run(
        [sys.executable, "-m", "eva_missions.cli", "validate", "a.yaml"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"a.yaml:4:16: {HERE}") and "include cycle" in line
    assert "Traceback" not in result.stderr


def test_an_included_pipe_is_not_a_regular_file(tmp_path: Path) -> None:
    import os

    os.mkfifo(tmp_path / "lib.yaml")  # reading it would wait for a writer
    (tmp_path / "main.yaml").write_text(
        "mission: main\nroot:\n  sequence:\n    - include: lib.yaml\n"
    )
    with pytest.raises(MissionError, match="cannot read included file 'lib.yaml': not a regular"):
        compile_mission(tmp_path / "main.yaml", {})
