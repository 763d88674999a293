"""eva watch: mounted detectors' alarms preempt the patrol, are confirmed or dismissed by
the robot's own measurement, and hand the patrol back. Real simulator over zenoh."""

from __future__ import annotations

import queue
from pathlib import Path

from conftest import EvaRun, eva, read_json, wait_until, write_world

from eva_missions import protocol
from eva_missions.transport.session import open_session

MISSIONS = ("missions/patrol.yaml", "missions/gas_alarm_response.yaml")
SHORT_LAP = ("--param", "laps=1", "--param", "route=[[2.75, -0.8], [3.5, 0.25]]")
# operator commands on a loaded machine: the executive answers between ticks
REMOTE_WAIT = ("--timeout", "15")


def _watch(tmp_path: Path, world_body: str, *extra: str) -> tuple[dict, Path]:
    world = write_world(tmp_path / "world", "map: map.yaml\ndock: [-0.5, 2.4, 0.0]\n" + world_body)
    report = tmp_path / "report"
    result = eva("watch", *extra, "--world", str(world), "--report", str(report), timeout=240)
    assert result.returncode == 0, result.stderr
    return read_json(report / "watch.json"), report


def test_confirmed_alarm_preempts_the_patrol_which_then_completes_its_lap(tmp_path: Path) -> None:
    # a leak 1.3 m from the detector: the detector reads about 34, above its threshold of 20
    watch, report = _watch(
        tmp_path,
        "gas_leaks: [{center: [1.3, 0.2], spread: 2.0, noise: 0.5}]\n"
        "gas_detectors: [{id: gd-1, position: [0.15, 0.84]}]\n",
        *MISSIONS,
        *SHORT_LAP,
    )
    assert len(watch["alarms"]) == 1
    alarm = watch["alarms"][0]
    assert alarm["detector"] == "gd-1" and alarm["outcome"] == "confirmed"
    assert alarm["measured_level"] > 5.0 and alarm["level"] > 20.0
    assert 0 < alarm["response_time_s"] <= 60.0
    runs = {run["mission"]: run for run in watch["runs"]}
    assert runs["gas_alarm_response"]["status"] == "SUCCESS"
    assert runs["patrol"]["status"] == "SUCCESS"  # resumed after the alarm and finished
    background = read_json(report / "background" / "report.json")
    kinds = [e["type"] for e in background["events"]]
    assert kinds.index("preempted") < kinds.index("resumed_after_alarm")
    reached = [
        e["detail"]["index"] for e in background["events"] if e["type"] == "checkpoint_reached"
    ]
    assert reached == [0, 1]
    alarm_report = read_json(report / alarm["report"] / "report.json")
    assert alarm_report["outcome"] == "confirmed" and alarm_report["alarm"]["detector"] == "gd-1"
    # the response's report holds the closed record (it was written before the close)
    assert alarm_report["alarm"] == alarm, alarm_report["alarm"]
    html = (report / alarm["report"] / "report.html").read_text()
    assert 'id="alarms"' in html and 'data-detector="gd-1"' in html
    assert read_json(report / "sim_truth.json")["collisions"] == 0


def test_spike_without_gas_is_dismissed(tmp_path: Path) -> None:
    watch, _ = _watch(
        tmp_path,
        "gas_detectors:\n"
        "  - {id: gd-1, position: [0.15, 0.84],\n"
        "     fault: {type: spike, at: 2.0, duration: 30.0, value: 45.0}}\n",
        *MISSIONS,
        *SHORT_LAP,
    )
    assert [a["outcome"] for a in watch["alarms"]] == ["dismissed"]
    assert watch["alarms"][0]["measured_level"] < 5.0
    assert {run["mission"]: run["status"] for run in watch["runs"]}["patrol"] == "SUCCESS"


def test_noise_alone_raises_no_alarm_with_the_default_hold(tmp_path: Path) -> None:
    # the original case: the detector's mean is 17.1 with noise 0.5 and the threshold 17.7
    trigger_mission = tmp_path / "noise_alarm.yaml"
    text = Path("missions/gas_alarm_response.yaml").read_text()
    trigger_mission.write_text(text.replace("threshold: 20.0}", "threshold: 17.7}"))
    watch, _ = _watch(
        tmp_path,
        "gas_leaks: [{center: [-1.5, 1.0], spread: 2.0, noise: 0.5}]\n"
        "gas_detectors: [{id: gd-1, position: [0.15, 0.84]}]\n",
        str(trigger_mission),
        "--duration",
        "600",
    )
    assert watch["alarms"] == []
    assert watch["sim_time_s"] >= 600


def test_alarm_storm_is_handled_once_per_detector_in_priority_order(tmp_path: Path) -> None:
    watch, _ = _watch(
        tmp_path,
        "gas_detectors:\n"
        "  - {id: gd-a, position: [0.15, 0.84],\n"
        "     fault: {type: spike, at: 3.0, duration: 60, value: 30}}\n"
        "  - {id: gd-b, position: [2.5, -1.5],\n"
        "     fault: {type: spike, at: 3.3, duration: 60, value: 50}}\n"
        "  - {id: gd-c, position: [4.5, -0.5],\n"
        "     fault: {type: spike, at: 3.6, duration: 60, value: 40}}\n",
        *MISSIONS,
        *SHORT_LAP,
    )
    assert sorted(a["detector"] for a in watch["alarms"]) == ["gd-a", "gd-b", "gd-c"]
    assert all(a["outcome"] == "dismissed" for a in watch["alarms"])
    handled = [e["detail"]["detector"] for e in watch["events"] if e["type"] == "alarm_handling"]
    assert handled == ["gd-b", "gd-c", "gd-a"]  # each once, the highest level first


def test_silent_detector_is_reported(tmp_path: Path) -> None:
    watch, _ = _watch(
        tmp_path,
        "gas_detectors:\n"
        "  - {id: gd-1, position: [0.15, 0.84], fault: {type: dropout, at: 5.0, duration: 100}}\n",
        "missions/gas_alarm_response.yaml",
        "--duration",
        "20",
    )
    silent = [e for e in watch["events"] if e["type"] == "detector_silent"]
    assert silent and silent[0]["detail"]["detector"] == "gd-1"
    assert 9.0 <= silent[0]["t"] <= 11.0  # last sample at 4 s, silent after 5 s without one


def test_watch_needs_a_triggered_mission(tmp_path: Path) -> None:
    result = eva("watch", "missions/patrol.yaml", "--report", str(tmp_path))
    assert result.returncode == 2
    assert "none of the files has a 'triggers' section" in result.stderr


def test_watch_answers_status_pause_and_cancel(tmp_path: Path, eva_run) -> None:
    world = write_world(
        tmp_path / "world", "map: map.yaml\ngas_detectors: [{id: gd-1, position: [0.15, 0.84]}]\n"
    )
    run = eva_run(
        *MISSIONS, "--world", str(world), report=tmp_path / "report", speed="2", command="watch"
    )
    background = tmp_path / "report" / "background" / "events.jsonl"
    assert wait_until(lambda: background.exists() and "skill_start" in background.read_text(), 60)
    status = eva("status", "--connect", run.control, *REMOTE_WAIT)
    assert status.returncode == 0 and '"mission": "watch"' in status.stdout
    assert '"background"' in status.stdout
    assert eva("pause", "--connect", run.control, *REMOTE_WAIT).returncode == 0
    assert "mission_paused" in background.read_text()
    # paused, the patrol still shows itself to monitors that join now (once a second)
    statuses: queue.SimpleQueue[dict] = queue.SimpleQueue()
    with open_session(connect=[run.control]) as monitor:
        subscriber = monitor.declare_subscriber(
            protocol.Keys(protocol.DEFAULT_ROBOT).mission("status"),
            lambda sample: statuses.put(protocol.decode(sample.payload.to_bytes())),
        )
        try:
            seen = statuses.get(timeout=15)
        finally:
            subscriber.undeclare()
    assert seen["mission"] == "patrol" and seen["state"] == "paused", seen
    assert eva("cancel", "--connect", run.control, *REMOTE_WAIT).returncode == 0
    returncode, stderr = run.finish(60)
    assert returncode == 130, stderr
    assert read_json(tmp_path / "report" / "watch.json")["status"] == "CANCELLED"


def test_a_second_watch_on_the_same_report_folder_is_refused(tmp_path: Path) -> None:
    # two watchers writing one journal and one state file tore each other's lines
    report = tmp_path / "report"
    first = EvaRun(*MISSIONS, report=report, speed="1", command="watch")
    try:
        assert wait_until(lambda: (report / ".eva.lock").exists(), 60)
        second = eva("watch", *MISSIONS, "--report", str(report), timeout=60)
        assert second.returncode == 2, second.stderr
        assert f"--report {report}: in use by another eva run or eva watch (pid " in second.stderr
        assert first.process.poll() is None  # the first goes on
    finally:
        first.stop()


def test_the_last_line_counts_failed_responses_apart(tmp_path: Path) -> None:
    from types import SimpleNamespace

    from eva_missions.watch import alarm_tally, cut_alarm_record

    alarms = [{"outcome": "confirmed"}, {"outcome": "failed"}, {"outcome": None}]
    assert alarm_tally(alarms) == "3 alarm(s), 1 handled, 1 failed"  # failed: not handled
    assert alarm_tally(alarms[:1]) == "1 alarm(s), 1 handled"
    # a response the watch's end cut off: failed, and its report folder named
    record = {"outcome": None, "report": None}
    run = SimpleNamespace(alarm=SimpleNamespace(record=record), directory=tmp_path / "alarm-01")
    cut_alarm_record(run, tmp_path)  # type: ignore[arg-type]
    assert record == {"outcome": "failed", "report": "alarm-01"}


def test_a_watch_whose_backend_dies_says_why_on_its_last_line(tmp_path: Path) -> None:
    import signal
    import subprocess
    import sys

    from conftest import ROOT, SimProcess

    world = write_world(tmp_path / "world", "map: map.yaml\n")
    sim = SimProcess(world, "2")
    sim.wait_listening()
    watch = subprocess.Popen(
        [sys.executable, "-m", "eva_missions.cli", "watch", *MISSIONS, *SHORT_LAP]
        + ["--connect", sim.endpoint, "--report", str(tmp_path / "r"), "--control", "none"],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        background = tmp_path / "r" / "background" / "events.jsonl"
        assert wait_until(
            lambda: background.exists() and "skill_start" in background.read_text(), 60
        )
        sim.process.send_signal(signal.SIGKILL)
        _, stderr = watch.communicate(timeout=60)
    finally:
        if watch.poll() is None:
            watch.kill()
            watch.communicate()
        sim.stop()
    assert watch.returncode == 1, stderr
    line = stderr.strip().splitlines()[-1]
    assert line.startswith("watch: FAILURE (backend_lost), 0 alarm(s)"), line


def test_the_shipped_alarm_world_raises_and_confirms_its_alarm(tmp_path: Path) -> None:
    """README mode 3's world: its leak keeps gd-1 above the threshold. (In the brief's
    vg12 the detector reads 17, below it: the README's command on that world showed a
    patrol and no alarm.)"""
    from conftest import ROOT

    from sim_backend.gas import GasField
    from sim_backend.world import load_world

    response = (ROOT / "missions" / "gas_alarm_response.yaml").read_text()
    assert "threshold: 20.0" in response  # the trigger's
    brief = load_world(ROOT / "worlds" / "vg12" / "world.yaml")
    for name, above in (("vg12", False), ("vg12_obstacles", False), ("vg12_alarm", True)):
        world = load_world(ROOT / "worlds" / name / "world.yaml")
        (detector,) = world.gas_detectors
        level = float(GasField(world.gas_leaks).mean(*detector.position))
        assert (level > 20.0) is above, (name, level)
    assert brief.gas_detectors[0].position == (0.15, 0.84)  # the brief's detector stays
    report = tmp_path / "report"
    result = eva(
        "watch", *MISSIONS, *SHORT_LAP, "--world", "worlds/vg12_alarm/world.yaml",
        "--duration", "120", "--report", str(report), "--control", "none", timeout=240,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    (alarm,) = read_json(report / "watch.json")["alarms"]
    assert alarm["detector"] == "gd-1" and alarm["outcome"] == "confirmed"
