"""Same seed, same mission, same world: the same report, apart from wall-clock fields."""

from __future__ import annotations

from pathlib import Path

from conftest import eva, read_json

WALL_CLOCK_FIELDS = ("wall_time_s",)


def _strip(report: dict) -> dict:
    return {k: v for k, v in report.items() if k not in WALL_CLOCK_FIELDS}


def test_two_runs_with_one_seed_give_the_same_report(tmp_path: Path) -> None:
    args = (
        "run",
        "missions/route.yaml",
        "--seed",
        "7",
        "--param",
        "route=[[1.0, -2.3], [2.75, -0.8]]",
    )
    first = eva(*args, "--report", str(tmp_path / "a"))
    second = eva(*args, "--report", str(tmp_path / "b"))
    assert first.returncode == 0 and second.returncode == 0, first.stderr + second.stderr
    a, b = read_json(tmp_path / "a" / "report.json"), read_json(tmp_path / "b" / "report.json")
    assert _strip(a) == _strip(b)
    assert read_json(tmp_path / "a" / "sim_truth.json") == read_json(
        tmp_path / "b" / "sim_truth.json"
    )


def test_another_seed_gives_another_run(tmp_path: Path) -> None:
    args = ("run", "missions/goto.yaml", "--param", "goal=[1.0, -2.3]")
    eva(*args, "--seed", "1", "--report", str(tmp_path / "a"), check=True)
    eva(*args, "--seed", "2", "--report", str(tmp_path / "b"), check=True)
    a, b = read_json(tmp_path / "a" / "report.json"), read_json(tmp_path / "b" / "report.json")
    assert a["path"] != b["path"]  # noise and particles differ with the seed
