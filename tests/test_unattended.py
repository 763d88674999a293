"""eva watch --schedule against the real simulator: a day's rounds with battery gating and
an alarm that preempts a round; a lockdown from the platform that holds across a SIGKILL
and restart; a return home that fails, raises intervention_needed (alert, webhook) and
keeps it across a restart."""

from __future__ import annotations

import json
import threading
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path

from conftest import EvaRun, eva, read_json, wait_until, write_world

ROOT = Path(__file__).resolve().parent.parent
PATROL = ROOT / "missions" / "patrol.yaml"
ALARM = "missions/gas_alarm_response.yaml"
CLOCK = "2026-12-14T06:00:00Z"
# a machine shared with other work stalls at times: ride out a step slower than 1.2 s
STALLS = ("--reconnect-s", "20")
ROUTE = "[[2.75, -0.8], [3.5, 0.25]]"


def _schedule(tmp_path: Path, rounds: str, head: str = "") -> Path:
    path = tmp_path / "schedule.yaml"
    path.write_text(
        f"timezone: Europe/Oslo\n{head}rounds:\n{rounds}".replace("PATROL", str(PATROL))
    )
    return path


def _events(report: Path) -> list[dict]:
    path = report / "watch-events.jsonl"
    if not path.exists():
        return []
    events = []
    for line in path.read_text().splitlines():
        try:
            events.append(json.loads(line))
        except json.JSONDecodeError:
            pass  # a line being written
    return events


def _types(report: Path) -> list[str]:
    return [e["type"] for e in _events(report)]


def _status(run: EvaRun) -> dict:
    result = eva("status", "--connect", run.control, timeout=30)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout)


def _sigkill(run: EvaRun) -> None:
    run.process.kill()
    run.process.wait()


def _cancel(run: EvaRun) -> None:
    """``eva cancel``: the watch ends CANCELLED (exit 130)."""
    assert eva("cancel", "--connect", run.control).returncode == 0
    returncode, stderr = run.finish(60)
    assert returncode == 130, stderr


def _no_duplicates(schedule: list[dict]) -> None:
    keys = [(r["round"], r["scheduled"]) for r in schedule]
    assert len(keys) == len(set(keys)), keys
    for run in schedule:
        same = [r for r in schedule if r["round"] == run["round"]]
        assert sum(r["outcome"] in ("queued", "running") for r in same) <= 1


def test_a_scheduled_day_charges_first_and_alarms_preempt_rounds(tmp_path: Path) -> None:
    # the robot starts at 0.40: the first round (06:05) waits for 0.45 while it charges;
    # a spike on gd-1 while that round drives is answered first, then the round goes on
    world = write_world(
        tmp_path / "world",
        "map: map.yaml\ndock: [-0.5, 2.4, 0.0]\nrobot: {start: [0, 0, 0], battery: 0.40}\n"
        "gas_detectors:\n  - {id: gd-1, position: [0.15, 0.84],\n"
        "     fault: {type: spike, at: 500.0, duration: 30.0, value: 45.0}}\n",
    )
    schedule = _schedule(
        tmp_path,
        f"  - name: patrol\n    mission: PATROL\n    params: {{laps: 1, route: {ROUTE}}}\n"
        "    every_minutes: 5\n    window_minutes: 10\n    battery_min: 0.45\n",
        head='start: "2026-12-14T07:05"\n',  # local time: 06:05 UTC, 06:10, ...
    )
    report = tmp_path / "report"
    result = eva(
        "watch", ALARM, "--world", str(world), "--schedule", str(schedule), "--report",
        str(report), "--clock-start", CLOCK, "--duration", "960", *STALLS, timeout=300,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    watch = read_json(report / "watch.json")
    runs = watch["schedule"]
    _no_duplicates(runs)
    first, second = runs[0], runs[1]
    assert first["scheduled"] == "2026-12-14T06:05:00+00:00"
    assert first["delayed"][0]["reason"] == "battery below 0.45: charging first"
    assert first["start"] > "2026-12-14T06:07" and first["outcome"] == "SUCCESS"
    # the second waits for the battery again (the first round used some), then runs
    assert second["scheduled"] == "2026-12-14T06:10:00+00:00" and second["start"] is not None
    assert second["outcome"] == "SUCCESS", second
    # the alarm came while the first round drove: it preempted the round, which finished
    assert [a["outcome"] for a in watch["alarms"]] == ["dismissed"]
    assert watch["alarms"][0]["raised_clock"].startswith("2026-12-14T06:")  # the watch clock
    round_report = read_json(report / first["report"] / "report.json")
    kinds = [e["type"] for e in round_report["events"]]
    assert kinds.index("preempted") < kinds.index("resumed_after_alarm")
    # after each round the robot went home, verified by the backend
    types = [e["type"] for e in watch["events"]]
    ended = [i for i, t in enumerate(types) if t == "round_ended"]
    assert all("home_verified" in types[i:] for i in ended)
    assert watch["home"]["state"] == "home" and not watch["home"]["intervention_needed"]
    assert read_json(report / "sim_truth.json")["collisions"] == 0
    assert read_json(report / "watch-state.json")["lockdown"]["active"] is False


def test_lockdown_holds_across_sigkill_and_release_lets_rounds_go_on(
    tmp_path: Path, sim_process
) -> None:
    world = write_world(
        tmp_path / "world",
        "map: map.yaml\ndock: [-0.5, 2.4, 0.0]\n"
        "gas_detectors: [{id: gd-1, position: [0.15, 0.84]}]\n",
    )
    sim = sim_process(world)  # lockstep: its clock stands still while no watcher steps it
    schedule = _schedule(
        tmp_path,
        f"  - name: patrol\n    mission: PATROL\n    params: {{laps: 2, route: {ROUTE}}}\n"
        "    every_minutes: 2\n    window_minutes: 1\n",
    )
    report = tmp_path / "report"
    args = (ALARM, "--connect", sim.endpoint, "--schedule", str(schedule), "--clock-start", CLOCK)
    args += STALLS
    started: list[EvaRun] = []

    def start() -> EvaRun:
        started.append(EvaRun(*args, report=report, speed="max", command="watch"))
        return started[-1]

    try:
        run = start()
        assert wait_until(lambda: "round_started" in _types(report), 120)
        # the platform orders a lockdown for the whole site
        lock = eva("lockdown", "--all", "--reason", "gas drill", "--connect", run.control)
        assert lock.returncode == 0, lock.stderr
        assert wait_until(
            lambda: "home_verified" in _types(report)[_types(report).index("lockdown") :], 120
        )
        home = [e for e in _events(report) if e["type"] == "home_verified"][-1]
        assert 0 < home["detail"]["since_lockdown_s"] <= 180  # home within 3 minutes
        status = _status(run)
        assert status["lockdown"]["active"] and status["lockdown"]["source"] == "platform"
        assert status["state"].startswith("lockdown, home")
        _sigkill(run)
        run = start()
        assert wait_until(lambda: "watch_restarted" in _types(report), 60)
        status = _status(run)
        assert status["lockdown"]["active"] and status["lockdown"]["reason"] == "gas drill"
        # orders that change nothing exit 1: a second lockdown, an acknowledgement of none
        again = eva("lockdown", "--reason", "again", "--connect", run.control)
        assert again.returncode == 1 and "already=True" in again.stdout, again.stdout
        assert eva("alerts", "--ack", "all", "--connect", run.control).returncode == 0
        assert eva("alerts", "--ack", "all", "--connect", run.control).returncode == 1
        # a round falls due while locked down: it waits, it does not start
        assert wait_until(
            lambda: any(
                d["reason"] == "lockdown"
                for r in _status(run)["queued_rounds"]
                for d in r["delayed"]
            ),
            120,
        )
        restarted = _types(report).index("watch_restarted")
        assert "round_started" not in _types(report)[restarted:]
        release = eva("release", "--connect", run.control)
        assert release.returncode == 0 and "ok=True" in release.stdout, release.stderr
        assert wait_until(lambda: "round_started" in _types(report)[restarted:], 60)
        # killed during a round: the run is recorded as interrupted, never started twice
        _sigkill(run)
        run = start()
        assert wait_until(lambda: _types(report).count("watch_restarted") == 2, 60)
        _cancel(run)
    finally:
        for proc in started:
            proc.stop()
    watch = read_json(report / "watch.json")
    runs = watch["schedule"]
    _no_duplicates(runs)
    assert runs[0]["outcome"] == "CANCELLED" and runs[0]["reason"] == "lockdown"
    (interrupted,) = [r for r in runs if r["outcome"] == "interrupted"]
    assert (report / interrupted["report"] / "events.jsonl").is_file()  # its journal, kept
    assert not watch["lockdown"]["active"]
    assert [a["kind"] for a in watch["alerts"]] == ["lockdown"]
    audit = [json.loads(line) for line in (report / "audit.jsonl").read_text().splitlines()]
    commands = [(a["command"], a["by"].startswith("local:")) for a in audit]
    assert commands == [
        ("site_lockdown", True),
        ("lockdown", True),
        ("acknowledge", True),
        ("acknowledge", True),
        ("release", True),
        ("cancel", True),
    ]


class _Receiver(BaseHTTPRequestHandler):
    received: list[dict] = []

    def do_POST(self) -> None:  # noqa: N802 (the http.server API)
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        type(self).received.append(body)
        self.send_response(503 if len(type(self).received) == 1 else 200)  # one refusal
        self.end_headers()

    def log_message(self, *args) -> None:
        pass


def test_return_home_that_fails_needs_intervention_and_keeps_it_across_restart(
    tmp_path: Path,
) -> None:
    # the dock is walled in: every drive home fails (unreachable)
    world = write_world(
        tmp_path / "world",
        "map: map.yaml\ndock: [-0.5, 2.4, 0.0]\n"
        "gas_detectors: [{id: gd-1, position: [0.15, 0.84]}]\nobstacles:\n"
        "  - {shape: box, center: [-0.5, 1.95], size: [1.3, 0.12]}\n"
        "  - {shape: box, center: [-1.1, 2.45], size: [0.12, 1.0]}\n"
        "  - {shape: box, center: [0.1, 2.45], size: [0.12, 1.0]}\n"
        "  - {shape: box, center: [-0.5, 2.9], size: [1.3, 0.12]}\n",
    )
    schedule = _schedule(
        tmp_path,
        f"  - name: patrol\n    mission: PATROL\n    params: {{laps: 1, route: {ROUTE}}}\n"
        "    every_minutes: 1\n",
        head="home_attempts: 2\n",
    )
    server = HTTPServer(("127.0.0.1", 0), _Receiver)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    report = tmp_path / "report"
    args = (
        ALARM, "--world", str(world), "--schedule", str(schedule), "--clock-start", CLOCK,
        "--webhook", f"http://127.0.0.1:{server.server_port}/eva", *STALLS,
    )  # fmt: skip
    started: list[EvaRun] = []
    try:
        started.append(EvaRun(*args, report=report, speed="max", command="watch"))
        run = started[-1]
        assert wait_until(lambda: "intervention_needed" in _types(report), 120)
        status = _status(run)
        assert status["intervention_needed"] and status["state"].startswith("intervention_needed")
        assert status["home"]["failures"] >= 2 and "unreachable" in status["home"]["last_failure"]
        assert wait_until(lambda: len(_Receiver.received) >= 2, 30)  # refused once, retried
        state = report / "watch-state.json"
        assert wait_until(lambda: any(d["ok"] for d in read_json(state)["webhook"]), 30)
        _sigkill(run)  # (had the delivery not reached the state, a restart resends it)
        started.append(EvaRun(*args, report=report, speed="max", command="watch"))
        run = started[-1]
        assert wait_until(lambda: "watch_restarted" in _types(report), 60)
        status = _status(run)
        assert status["intervention_needed"]  # kept, and still not home
        # the watcher publishes its own status while no round runs: the monitor shows it
        monitor = eva("monitor", "--once", "--duration", "10", "--connect", run.control)
        assert monitor.returncode == 0 and "intervention_needed" in monitor.stdout, monitor
        assert status["home"]["state"] != "home"
        # the clock goes on from where it was though the embedded simulator began at 0
        before = [e for e in _events(report) if e["type"] == "intervention_needed"][0]["at"]
        assert status["clock"] > before
        alerts = eva("alerts", "--connect", run.control)
        assert alerts.returncode == 0, alerts.stderr
        listed = json.loads(alerts.stdout)
        assert [a["kind"] for a in listed["alerts"]] == ["intervention_needed"]
        assert listed["open"] == 1  # no second alert for the same condition after the restart
        ack = eva("alerts", "--ack", "1", "--connect", run.control)
        assert ack.returncode == 0 and "acknowledged=[1]" in ack.stdout, ack.stderr
        bad = eva("alerts", "--ack", "9", "--connect", run.control)
        assert bad.returncode == 1 and "there is no alert 9" in bad.stderr
        _cancel(run)
    finally:
        for proc in started:
            proc.stop()
        server.shutdown()
        server.server_close()
    watch = read_json(report / "watch.json")
    assert watch["home"]["intervention_needed"]
    assert watch["alerts"][0]["acknowledged"]["by"].startswith("local:")
    delays = {d["reason"] for r in watch["schedule"] for d in r["delayed"]}
    assert "intervention_needed" in delays  # no round started with the robot stranded
    assert all(r["start"] is None for r in watch["schedule"])
    posted = [r["alert"]["kind"] for r in _Receiver.received]
    assert posted == ["intervention_needed", "intervention_needed"]
    audit = [
        json.loads(line)["command"] for line in (report / "audit.jsonl").read_text().splitlines()
    ]
    assert audit == ["acknowledge", "acknowledge", "cancel"]


def test_the_watch_ending_in_the_tick_a_round_starts_cancels_the_round(tmp_path: Path) -> None:
    # a round every 5 minutes from the clock start, and the watch ends at 300 s: the
    # second round starts in the watch's last tick and is halted before its first tick
    # (its skills never started: halting them was an AttributeError, and no report)
    mission = tmp_path / "short.yaml"
    mission.write_text(f"mission: short\nroot:\n  follow_route: {{waypoints: {ROUTE}}}\n")
    schedule = tmp_path / "s.yaml"
    schedule.write_text(
        f"timezone: UTC\nrounds:\n  - {{name: short, mission: {mission}, every_minutes: 5}}\n"
    )
    report = tmp_path / "report"
    result = eva(
        "watch", ALARM, "--schedule", str(schedule), "--report", str(report),
        "--clock-start", "2026-12-14T00:00:00Z", "--duration", "300", *STALLS, timeout=120,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    runs = read_json(report / "watch.json")["schedule"]
    assert [(r["scheduled"][11:19], r["outcome"]) for r in runs] == [
        ("00:00:00", "SUCCESS"),
        ("00:05:00", "CANCELLED"),
    ]
    assert runs[1]["reason"] == "watch_ended"
    assert _types(report)[-1] == "watch_stopped"


class _Keeper(BaseHTTPRequestHandler):
    """A receiver that takes every alert, with its Idempotency-Key."""

    received: list[tuple[dict, str | None]] = []

    def do_POST(self) -> None:  # noqa: N802 (the http.server API)
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        type(self).received.append((body["alert"], self.headers.get("Idempotency-Key")))
        self.send_response(200)
        self.end_headers()

    def log_message(self, *args) -> None:
        pass


def test_an_alert_the_receiver_missed_is_sent_after_a_restart(tmp_path: Path) -> None:
    # the receiver is down when the lockdown's alert is raised, and the watcher is killed
    # while it retries: the restarted watcher sends it again once the receiver is up
    from eva_missions.transport.session import free_loopback_endpoint

    port = int(free_loopback_endpoint().rsplit(":", 1)[1])
    schedule = _schedule(tmp_path, "  - name: patrol\n    mission: PATROL\n    times: ['23:00']\n")
    report = tmp_path / "report"
    args = (
        ALARM, "--schedule", str(schedule), "--clock-start", CLOCK,
        "--webhook", f"http://127.0.0.1:{port}/", *STALLS,
    )  # fmt: skip
    started: list[EvaRun] = []

    def start() -> EvaRun:
        started.append(EvaRun(*args, report=report, speed="1", command="watch"))
        return started[-1]

    server = None
    try:
        run = start()
        assert wait_until(lambda: "watch_started" in _types(report), 60)
        assert eva("lockdown", "--reason", "drill", "--connect", run.control).returncode == 0
        assert wait_until(
            lambda: (
                (report / "watch-state.json").exists()
                and read_json(report / "watch-state.json")["alerts"]
            ),
            30,
        )
        _sigkill(run)  # SIGKILL while the webhook retries
        server = HTTPServer(("127.0.0.1", port), _Keeper)
        threading.Thread(target=server.serve_forever, daemon=True).start()
        run = start()
        assert wait_until(lambda: _Keeper.received, 30), "the missed alert never came"
        _cancel(run)
    finally:
        for proc in started:
            proc.stop()
        if server is not None:
            server.shutdown()
            server.server_close()
    (alert, key), *_ = _Keeper.received
    assert alert["id"] == 1 and alert["kind"] == "lockdown"
    assert key == f"eva-alert-1-{alert['at']}"
    watch = read_json(report / "watch.json")
    assert {"id": 1, "attempts": 1, "ok": True, "error": None} in watch["webhook"]
    assert all(e.get("at") for e in watch["events"])  # the watch clock on every event


def test_a_watch_that_loses_its_backend_raises_an_alert(tmp_path: Path, sim_process) -> None:
    # an unattended watch that dies says so: an alert (and the webhook), not only exit 1
    sim = sim_process()
    schedule = _schedule(tmp_path, "  - name: patrol\n    mission: PATROL\n    times: ['23:00']\n")
    report = tmp_path / "report"
    run = EvaRun(
        ALARM, "--connect", sim.endpoint, "--schedule", str(schedule), "--clock-start", CLOCK,
        report=report, speed="max", command="watch", ride_out_stalls=False,
    )  # fmt: skip
    try:
        assert wait_until(lambda: "watch_started" in _types(report), 60)
        sim.process.kill()
        returncode, stderr = run.finish(60)
    finally:
        run.stop()
    assert returncode == 1, stderr
    watch = read_json(report / "watch.json")
    (alert,) = [a for a in watch["alerts"] if a["kind"] == "watch_failed"]
    assert alert["message"].startswith("eva watch stopped: the backend was lost")
    assert read_json(report / "watch-state.json")["alerts"][-1]["kind"] == "watch_failed"
