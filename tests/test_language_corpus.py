"""The corpus of broken mission files: each gives its expected first message at line:col,
as one-line diagnostics, never a traceback or another exception."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from eva_missions.language.commands import validate_command
from eva_missions.language.compiler import compile_mission
from eva_missions.language.errors import MissionError

CORPUS = Path(__file__).resolve().parent / "corpus"
EXPECTED: dict[str, dict[str, str]] = yaml.safe_load((CORPUS / "expected.yaml").read_text())


def test_corpus_is_complete() -> None:
    files = {p.stem for p in (CORPUS / "bad").glob("*.yaml")}
    assert files == set(EXPECTED) and len(files) >= 40


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_bad_file_gives_expected_message(name: str) -> None:
    path = CORPUS / "bad" / f"{name}.yaml"
    with pytest.raises(MissionError) as info:
        compile_mission(path)
    first = info.value.diagnostics[0]
    expected = EXPECTED[name]
    assert f"{first.line}:{first.col}" == expected["at"], str(first)
    assert expected["message"] in first.message
    assert all("\n" not in str(d) for d in info.value.diagnostics)


def test_validate_reports_every_file_with_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    files = sorted(str(p) for p in (CORPUS / "bad").glob("*.yaml"))
    assert validate_command(files) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    for line in err.strip().splitlines():
        file, row, col, _ = line.split(":", 3)
        assert file.endswith((".yaml", ".txt")) and row.isdigit() and col.isdigit()


def test_validate_in_a_child_process_never_tracebacks() -> None:
    code = (
        "import sys; from eva_missions.language.commands import validate_command; "
        "sys.exit(validate_command(sys.argv[1:]))"
    )
    files = [
        str(CORPUS / "bad" / f"{n}.yaml")
        for n in ("binary_garbage", "alias_bomb", "deep_nesting", "tag")
    ]
    result = subprocess.run(
        [sys.executable, "-c", code, *files],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=CORPUS.parent.parent,
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 4
