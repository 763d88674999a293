"""The conformance suite run against a driver from outside the project, as an integrator
runs it (``EVA_CONFORMANCE_DRIVER=module:attribute``, docs/drivers.md): here the toy
driver of ``tests/toy_driver.py``, which has neither scan nor camera."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from conftest import ROOT


def _suite(spec: str, fault: str = "") -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-n", "0", "-p", "no:cacheprovider", "-rs"]
        + ["tests/conformance"],
        cwd=ROOT,
        env={
            **os.environ,
            "EVA_CONFORMANCE_DRIVER": spec,
            "PYTHONPATH": str(ROOT / "tests"),
            "TOY_FAULT": fault,
        },
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_an_outside_driver_is_checked_alone_and_its_missing_capabilities_skipped() -> None:
    result = _suite("toy_driver:ToyHandle")
    assert result.returncode == 0, result.stdout[-3000:]
    summary = result.stdout.strip().splitlines()[-1]
    # every contract test passes but the two of capabilities the toy lacks
    assert re.fullmatch(r"\d+ passed, 2 skipped in [\d.]+s( \(.*\))?", summary), summary
    assert "declares none of scan" in result.stdout
    assert "declares none of camera/rgb" in result.stdout
    assert "[sim]" not in result.stdout and "[ros1]" not in result.stdout


def test_a_driver_spec_that_does_not_import_stops_the_suite_saying_why() -> None:
    result = _suite("no_such_module:Handle")
    assert result.returncode == 2  # collection stopped: no test ran against anything
    message = "EVA_CONFORMANCE_DRIVER='no_such_module:Handle': No module named 'no_such_module'"
    assert message in result.stdout
    assert " passed" not in result.stdout


def test_a_driver_that_declares_sensors_it_does_not_report_fails() -> None:
    # the toy with TOY_FAULT=sensors declares gas and battery, and both raise
    result = _suite("toy_driver:ToyHandle", fault="sensors")
    assert result.returncode == 1, result.stdout[-3000:]
    summary = result.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"1 failed, \d+ passed, 2 skipped in [\d.]+s( \(.*\))?", summary), summary
    assert "_ test_declared_sensors_report[outside] _" in result.stdout
    assert "battery declared, but the snapshot's battery is null" in result.stdout
