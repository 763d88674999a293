"""The embedding API as the adapter uses it, without ISAR: a mission compiled from a
document in memory runs on a thread of its own against ``eva sim``; pause, resume and
stop come from another thread (this one) and only enqueue."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from isar_harness import BOX, SimProbe, Simulator, write_world

from eva_isar.mission import CALL_TIMEOUT_S, MissionRun
from eva_isar.translate import CO2, IMAGE, TaskSpec, build_document
from eva_missions.backend import Backend
from eva_missions.language.compiler import compile_document
from eva_missions.transport.session import open_session

# One worker runs every ISAR test: a real ISAR (its loop keeps most of a core busy)
# beside the mission-thread tests starved their simulator.
pytestmark = pytest.mark.xdist_group("isar")

SPEED = 2.0


@pytest.fixture(scope="module")
def backend(tmp_path_factory):
    root = tmp_path_factory.mktemp("mission_thread")
    sim = Simulator(root / "sim", world=str(write_world(root / "world")), speed=SPEED)
    session = open_session(connect=[sim.endpoint])
    # The adapter's call timeout; and a grace for a loaded test machine's link stalls,
    # which would otherwise lose this module's one backend for every later test (a
    # loaded run's pause test ended partially_successful, and the next one never began).
    backend = Backend(session, "eva", call_timeout_s=CALL_TIMEOUT_S, reconnect_s=20.0)
    probe = SimProbe(sim.endpoint)
    try:
        backend.connect(20.0)
        yield backend, probe, root
    finally:
        probe.close()
        backend.close()
        session.close()
        sim.close()


def _run(backend: Backend, root: Path, name: str, tasks: list[TaskSpec]) -> MissionRun:
    compiled = compile_document(build_document(name, tasks), f"isar:{name}")
    run = MissionRun(name, tasks, compiled, backend, root / name)
    run.start()
    return run


def _wait(predicate, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def _story(run: MissionRun) -> str:
    """What a failed assertion should show: each task's (status, reason, message) and the
    mission's last journal events (a loaded CI run once ended this one
    partially_successful, with nothing to say why)."""
    tasks = {spec.task_id: run.task_status(spec.task_id) for spec in run.specs}
    events = run.executive.ctx.events[-15:] if run.executive is not None else []
    tail = [(e.get("type"), e.get("node"), e.get("detail")) for e in events]
    return f"outcome {run.outcome} ({run.reason}); tasks {tasks}; last events {tail}"


def test_pause_and_resume_from_another_thread(backend) -> None:
    backend, probe, root = backend
    tasks = [
        TaskSpec("far", IMAGE, (-2.0, -2.0, 0.0), (-2.0, -2.6)),
        TaskSpec("gas", CO2, (-2.0, 1.0, 0.0)),
    ]
    run = _run(backend, root, "pr", tasks)
    _wait(lambda: run.task_status("far")[0] == "in_progress", 20.0)
    probe.wait(moving=True, timeout_s=10.0)
    assert run.pause()  # returns once the ticking thread has applied it
    assert run.mission_status() == "paused" and run.task_status("far")[0] == "paused"
    probe.wait(moving=False, timeout_s=1.0)
    assert run.task_status("gas")[0] == "not_started"
    assert run.resume()
    assert run.mission_status() == "in_progress"
    _wait(lambda: not run.running, 90.0)
    assert run.mission_status() == "successful", _story(run)
    assert [run.task_status(t)[0] for t in ("far", "gas")] == ["successful", "successful"]
    state = run.task_state("gas")
    assert state.record is not None and state.record["n"] >= 1
    shot = run.task_state("far").record
    assert shot is not None and (root / "pr" / shot["photo"]).is_file()


def test_stop_cancels_and_reports_the_running_task_cancelled(backend) -> None:
    backend, probe, root = backend
    tasks = [TaskSpec("img", IMAGE, (1.0, -0.5, 0.0), BOX), TaskSpec("gas", CO2, (-2.0, 1.0, 0))]
    run = _run(backend, root, "st", tasks)
    _wait(lambda: run.task_status("img")[0] == "in_progress", 20.0)
    probe.wait(moving=True, timeout_s=10.0)
    assert run.stop()
    assert not probe.moving()
    assert run.mission_status() == "cancelled"
    assert run.task_status("img")[0] == "cancelled"
    assert run.task_status("gas")[0] == "not_started"
