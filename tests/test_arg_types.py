"""The command lines' argument types (eva_missions.arg_types): what each takes and refuses."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from eva_missions import arg_types


@pytest.mark.parametrize("text, value", [("0.5", 0.5), ("3600", 3600.0), ("1e6", 1e6)])
def test_positive_seconds_takes_finite_durations_above_zero(text: str, value: float) -> None:
    assert arg_types.positive_seconds(text) == value


@pytest.mark.parametrize("text", ["0", "-0.1", "nan", "inf", "-inf", "", "ten"])
def test_positive_seconds_refuses_the_rest(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        arg_types.positive_seconds(text)


@pytest.mark.parametrize("text", ["-1", "3601", "nan", "x"])
def test_bounded_seconds_refuses_outside_zero_to_an_hour(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        arg_types.bounded_seconds(text)
    assert arg_types.bounded_seconds("0") == 0.0 and arg_types.bounded_seconds("3600") == 3600.0


def test_seed_takes_non_negative_integers_only() -> None:
    assert arg_types.seed("0") == 0 and arg_types.seed("42") == 42
    for text in ("-1", "1.5", "x", str(arg_types.SEED_MAX + 1)):
        with pytest.raises(argparse.ArgumentTypeError):
            arg_types.seed(text)


def test_output_file_is_no_folder_and_has_a_folder_to_go_in(tmp_path: Path) -> None:
    assert arg_types.output_file(str(tmp_path / "truth.json")) == tmp_path / "truth.json"
    # a folder still to be made (eva run's report folder) is fine: the writer makes it
    later = tmp_path / "report" / "sim_truth.json"
    assert arg_types.output_file(str(later)) == later
    with pytest.raises(argparse.ArgumentTypeError, match="is a folder"):
        arg_types.output_file(str(tmp_path))
    (tmp_path / "file").write_text("x")
    with pytest.raises(argparse.ArgumentTypeError, match="is a file, not a folder"):
        arg_types.output_file(str(tmp_path / "file" / "truth.json"))


def test_time_factor_takes_factors_up_to_its_maximum() -> None:
    factor = arg_types.time_factor(50.0)
    assert factor("0.5") == 0.5 and factor("50") == 50.0
    for text in ("0", "-1", "50.1", "nan", "inf", "max"):
        with pytest.raises(argparse.ArgumentTypeError):
            factor(text)


def test_the_simulators_speed_is_a_factor_or_max() -> None:
    from sim_backend.main import parse_speed

    assert parse_speed("max") is None and parse_speed("1000") == 1000.0
    with pytest.raises(argparse.ArgumentTypeError, match="or 'max'"):
        parse_speed("fast")
