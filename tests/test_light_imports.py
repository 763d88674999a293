"""Backend processes stay light: the protocol and the SDK do not load the executive."""

from __future__ import annotations

import subprocess
import sys

from conftest import ROOT

HEAVY = ("py_trees", "eva_missions.language.compiler", "eva_missions.executive", "skills")


def _loaded_after(statement: str) -> list[str]:
    code = f"import sys; {statement}; print(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    return out.stdout.split()


def test_the_protocol_loads_neither_py_trees_nor_the_compiler() -> None:
    assert _loaded_after("import eva_missions.protocol") == []
    assert _loaded_after("import eva_missions") == []


def test_a_simulator_backend_process_loads_no_executive_code() -> None:
    statement = (
        "import sim_backend.main, eva_backend.server, sim_backend.driver, "
        "sim_backend.simulator, eva_backend.velocity_goals, eva_backend.perception"
    )
    assert _loaded_after(statement) == []


def test_the_startup_benchmark_runs_and_says_what_it_measured() -> None:
    sys.path.insert(0, str(ROOT))
    from benchmarks import backend_startup

    figures = backend_startup.run(smoke=True)
    assert 0 < figures["alive_median_s"] < 30
    assert figures["protocol"]["loads_py_trees"] is False
    assert "start to alive" in backend_startup.tables(figures)["startup"]


def test_eva_run_starts_its_simulator_before_it_loads_the_executive() -> None:
    # cli.main spawns the embedded simulator (embedded_sim) before it imports the runner:
    # neither may pull in the compiler or the skills, or the child starts that much later.
    assert _loaded_after("import eva_missions.cli, eva_missions.embedded_sim") == []
