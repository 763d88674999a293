"""Issue 19 (3, 6): --param for validate/show, validate --world, invalid_goal says why,
an ask_operator default outside its options is a validation error."""

from __future__ import annotations

from pathlib import Path

from tests.conftest import VG12, eva, read_json

NEEDS_PARAM = """mission: needs
params:
  spot: {type: pose}
root:
  sequence:
    - navigate: {goal: $spot}
    - follow_route: {waypoints: [[0, 0], [0.5, 0.0]]}
"""


def _write(tmp_path: Path, text: str, name: str = "m.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_validate_and_show_take_params(tmp_path: Path) -> None:
    mission = _write(tmp_path, NEEDS_PARAM)
    assert "needs parameter 'spot'" in eva("validate", str(mission)).stderr
    result = eva("validate", str(mission), "--param", "spot=[0.5, 0.0]")
    assert result.returncode == 0, result.stderr
    assert "ok (" in result.stdout
    result = eva("show", str(mission), "--param", "spot=[0.5, 0.0]")
    assert result.returncode == 0 and "navigate" in result.stdout, result.stderr
    bad = eva("validate", str(mission), "--param", "spot=[a, b]")
    assert bad.returncode == 2 and "spot" in bad.stderr and "Traceback" not in bad.stderr


def test_validate_world_checks_goals_against_the_map(tmp_path: Path) -> None:
    mission = _write(tmp_path, NEEDS_PARAM)
    ok = eva("validate", str(mission), "--param", "spot=[0.5, 0.0]", "--world", str(VG12))
    assert ok.returncode == 0, ok.stderr
    off = eva("validate", str(mission), "--param", "spot=[40, 0]", "--world", str(VG12))
    assert off.returncode == 2
    assert f"{mission}:3:9" not in off.stderr  # the parameter's use, not its declaration
    assert "off the map" in off.stderr and ":6:" in off.stderr, off.stderr
    walls = _write(tmp_path, NEEDS_PARAM.replace("[0.5, 0.0]]", "[0.7, -2.6], [-9.5, 9.0]]"))
    result = eva("validate", str(walls), "--param", "spot=[0.5, 0]", "--world", str(VG12))
    assert result.returncode == 2
    # every bad checkpoint, not only the first
    assert "'waypoints' checkpoint 1: (0.7, -2.6) is too close to a wall" in result.stderr
    assert "; checkpoint 2: (-9.5, 9) is in unknown space" in result.stderr
    assert eva("validate", str(walls), "--param", "spot=[0.5, 0]").returncode == 0  # no world
    missing = eva("validate", str(mission), "--world", str(tmp_path / "nope"))
    assert missing.returncode == 2 and "--world" in missing.stderr
    assert "Traceback" not in missing.stderr


def test_ask_operator_default_must_be_an_option(tmp_path: Path) -> None:
    mission = _write(
        tmp_path,
        "mission: q\nroot:\n  ask_operator: {question: go?, "
        "options: [retry, skip], default: abort}\n",
    )
    result = eva("validate", str(mission))
    assert result.returncode == 2
    assert ":3:" in result.stderr and "default 'abort' is not one of the options" in result.stderr
    implicit = _write(
        tmp_path,
        "mission: q\nroot:\n  ask_operator: {question: go?, options: [retry, skip]}\n",
        "i.yaml",
    )
    assert "default 'no'" in eva("validate", str(implicit)).stderr


def test_invalid_goal_says_why(tmp_path: Path) -> None:
    # off the map is the same check, seen at validation above
    cases = {"wall": ("[0.7, -2.6]", "wall"), "unknown": ("[-9.5, 9.0]", "unknown space")}
    for name, (goal, words) in cases.items():
        report = tmp_path / name
        result = eva(
            "run",
            "missions/goto.yaml",
            "--report",
            str(report),
            "--speed",
            "max",
            "--param",
            f"goal={goal}",
        )
        assert result.returncode == 1, result.stderr
        data = read_json(report / "report.json")
        assert data["reason"] == "invalid_goal"
        failures = [e for e in data["events"] if e["type"] == "skill_failure"]
        assert words in failures[0]["detail"]["message"], failures[0]
