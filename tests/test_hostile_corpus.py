"""The hostile corpus (tests/corpus/hostile/cases.yaml), run as an attacker would run it.

Each case runs the real ``eva`` command in a child process, inside a sandbox folder of its
own: ``eva validate`` must end within 10 s, ``eva run`` (embedded lockstep simulator)
within 30 s; the exit status is the one listed (1 or 2), no traceback, the child's peak
memory under 500 MB, nothing written anywhere in the sandbox but the report folder, and
every run that starts leaves a report whose status is FAILURE with the listed reason.

Time and memory are those of the case's whole process tree (``RUSAGE_CHILDREN`` of a
launcher process per case: the executive and, for runs, the simulator). The time limit
holds for CPU seconds (user + system), which on an idle two-core machine is the wall
time (the lockstep simulator and the executive take turns), and which a shared, loaded
machine does not inflate; a case still running after three times its limit of wall time
is killed and fails, so a hang fails too.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parent.parent
HOSTILE = ROOT / "tests" / "corpus" / "hostile"
CASES: dict[str, dict] = yaml.safe_load((HOSTILE / "cases.yaml").read_text())
LIMIT_S = {"validate": 10.0, "run": 30.0}
WALL_FACTOR = 3.0  # wall-clock kill, as a multiple of the limit (a loaded machine)
MAX_RSS_KB = 500 * 1024
# A control character other than the newline in anything printed is an injection.
CONTROL = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f]")

# Runs one command; prints its exit status, the peak RSS (KB) and the CPU seconds of its
# process tree, and its wall seconds.
LAUNCHER = """
import resource, subprocess, sys, time
started = time.monotonic()
try:
    code = subprocess.run(sys.argv[2:], timeout=float(sys.argv[1])).returncode
except subprocess.TimeoutExpired:
    code = 'timeout'
usage = resource.getrusage(resource.RUSAGE_CHILDREN)
print(code, usage.ru_maxrss, usage.ru_utime + usage.ru_stime, time.monotonic() - started,
      file=sys.stderr)
"""


def _files(root: Path) -> set[Path]:
    return {p.relative_to(root) for p in root.rglob("*") if p.is_file() or p.is_symlink()}


def _anchor_bomb(levels: int) -> str:
    """``[&a0 [1], &a1 [*a0, *a0], ...]``: 2**levels elements from a few hundred bytes."""
    parts = ["&a0 [1]"] + [f"&a{i} [*a{i - 1}, *a{i - 1}]" for i in range(1, levels)]
    return "[" + ", ".join(parts) + "]"


def _run_case(case: dict, sandbox: Path) -> tuple[int | str, int, float, str, str]:
    """(exit status, peak RSS KB, CPU s, stdout, stderr) of one case run in ``sandbox/work``."""
    work = sandbox / "work"
    mission = str(sandbox / "corpus" / case["file"])
    if case["mode"] == "validate":
        args = ["validate", mission]
    else:
        args = ["run", mission, "--report", "report", "--control", "none"]
        if "param_bomb" in case:
            args += ["--param", f"p={_anchor_bomb(case['param_bomb'])}"]
    limit = LIMIT_S[case["mode"]] * WALL_FACTOR
    command = [
        sys.executable,
        "-c",
        LAUNCHER,
        str(limit),
        sys.executable,
        "-m",
        "eva_missions.cli",
        *args,
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("EVA_MISSION_LIBRARY", None)
    result = subprocess.run(
        command, cwd=work, capture_output=True, text=True, timeout=limit + 30, env=env
    )
    *output, last = result.stderr.rstrip("\n").split("\n")
    code, rss, cpu, _wall = last.split()
    status = code if code == "timeout" else int(code)
    return status, int(rss), float(cpu), result.stdout, "\n".join(output)


@pytest.fixture()
def sandbox(tmp_path: Path) -> Path:
    box = tmp_path / "sandbox"
    shutil.copytree(HOSTILE, box / "corpus")
    (box / "work").mkdir()
    return box


def test_corpus_lists_every_file() -> None:
    listed = {case["file"] for case in CASES.values()}
    files = {str(p.relative_to(HOSTILE)) for p in HOSTILE.glob("*/*.yaml")}
    # included files are reached through their cases, not run on their own
    reached = {f for f in files if f.startswith(("include_fanout/", "validate/lib/"))}
    assert listed <= files and files - listed <= reached
    assert {c["mode"] for c in CASES.values()} == {"validate", "run"}


@pytest.mark.parametrize("name", sorted(CASES))
def test_hostile_case(name: str, sandbox: Path) -> None:
    case = CASES[name]
    before = _files(sandbox.parent)
    code, rss_kb, cpu_s, out, err = _run_case(case, sandbox)
    assert code == case["exit"], f"{name}: exit {code}\n{err[-2000:]}"
    assert cpu_s < LIMIT_S[case["mode"]], f"{name}: {cpu_s:.1f} s of CPU"
    assert "Traceback" not in err and "Traceback" not in out, err[-2000:]
    assert rss_kb < MAX_RSS_KB, f"{name}: peak memory {rss_kb // 1024} MB"
    assert not CONTROL.search(out) and not CONTROL.search(err), "raw control characters printed"
    assert len(err) < 200_000, f"{name}: {len(err)} bytes of diagnostics"
    if "expect" in case:
        assert case["expect"] in out + err, err[-2000:]
    created = _files(sandbox.parent) - before
    report = Path("sandbox", "work", "report")
    outside = {p for p in created if report not in p.parents}
    assert not outside, f"{name}: written outside the report folder: {sorted(outside)}"
    if case["mode"] == "run" and case["exit"] == 1:
        _check_report(case, sandbox / "work" / "report")
    else:
        assert not created, f"{name}: wrote {sorted(created)}"


def _check_report(case: dict, report_dir: Path) -> None:
    report = json.loads((report_dir / "report.json").read_text())
    assert report["status"] == "FAILURE" and report["reason"] == case["reason"]
    types = [e["type"] for e in report["events"]]
    assert types[0] == "mission_start" and types[-1] == "mission_end"
    journal = (report_dir / "events.jsonl").read_text()
    assert json.loads(journal.splitlines()[-1])["type"] == "mission_end"
    if "journal" in case:
        assert case["journal"] in journal
    if case.get("photo"):
        photos = [e["detail"]["photo"] for e in report["events"] if e["type"] == "photo"]
        assert len(photos) == 1 and re.fullmatch(r"photos/[A-Za-z0-9_.-]+\.png", photos[0])
        assert (report_dir / photos[0]).stat().st_size > 0


def test_include_through_a_symlink_says_nothing_of_the_target(sandbox: Path) -> None:
    """A symlink in the mission folder to a file outside, one to nothing, a plain path
    outside: the same message, with nothing of the target's contents or existence."""
    folder = sandbox / "corpus" / "validate"
    (folder / "to_passwd.yaml").symlink_to("/etc/passwd")
    (folder / "to_nothing.yaml").symlink_to("/no/such/file.yaml")
    messages = []
    for target in ("to_passwd.yaml", "to_nothing.yaml"):
        mission = folder / f"via_{target}"
        mission.write_text(f"mission: m\nroot:\n  include: {target}\n")
        result = subprocess.run(
            [sys.executable, "-m", "eva_missions.cli", "validate", str(mission)],
            capture_output=True,
            text=True,
            timeout=30,
            cwd=ROOT,
        )
        assert result.returncode == 2 and "Traceback" not in result.stderr
        line = result.stderr.strip()
        assert line.endswith(f"cannot include '{target}': outside the mission folder"), line
        messages.append(line.replace(target, "T"))
    assert messages[0] == messages[1]
    assert "root:x:" not in messages[0] and "/etc" not in messages[0]
