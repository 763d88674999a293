"""The "did you mean" of the diagnostics: the nearest known name, or nothing."""

from __future__ import annotations

from eva_missions.language.suggest import did_you_mean, nearest


def test_a_typo_finds_the_name_meant_and_a_stranger_finds_none() -> None:
    assert nearest("defualt", ("type", "default", "min")) == "default"
    assert nearest("colour", ("type", "default", "min")) is None
    assert did_you_mean("paramz", ("mission", "params")) == "did you mean 'params'? "
    assert did_you_mean("weather", ("mission", "params")) == ""


def test_a_higher_cutoff_asks_for_a_closer_name() -> None:
    assert nearest("on_fail", ("on_failure",), cutoff=0.6) == "on_failure"
    assert nearest("on_fail", ("on_failure",), cutoff=0.9) is None
