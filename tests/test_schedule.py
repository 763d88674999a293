"""Schedules: loading with FILE:LINE:COL, recurrences in a time zone (dateutil), the queue's
rules (no duplicates, missed-run policies, blackouts, battery, priority), and the pieces
the unattended watcher keeps: state file, alerts and webhook, the return-home machine."""

from __future__ import annotations

import json
import re
import threading
from datetime import datetime, timedelta, timezone
from http.server import BaseHTTPRequestHandler, HTTPServer
from pathlib import Path
from types import SimpleNamespace

import pytest
from conftest import eva

from eva_missions.alerts import Alerts, Webhook
from eva_missions.homing import Homing
from eva_missions.language.errors import MissionError
from eva_missions.schedule import Scheduler, load_schedule
from eva_missions.watch_state import StateError, load_state, save_state

ROOT = Path(__file__).resolve().parent.parent
PATROL = ROOT / "missions" / "patrol.yaml"
T0 = datetime(2026, 12, 14, 6, 0, tzinfo=timezone.utc)


def _schedule(tmp_path: Path, body: str):
    path = tmp_path / "schedule.yaml"
    path.write_text(body.replace("PATROL", str(PATROL)))
    return load_schedule(path)


def _round(extra: str = "", name: str = "patrol") -> str:
    return f"  - name: {name}\n    mission: PATROL\n    params: {{laps: 1}}\n{extra}"


def test_errors_point_at_file_line_and_column(tmp_path: Path) -> None:
    body = (
        "timezone: Mars/Olympus\n"
        "rounds:\n"
        "  - name: patrol\n"
        "    mission: PATROL\n"
        "    times: ['25:00']\n"
        "    missed: sometimes\n"
        "    colour: red\n"
        "  - name: other\n"
        "    mission: nowhere.yaml\n"
        "    every_minutes: 10\n"
        "    times: ['08:00']\n"
    )
    with pytest.raises(MissionError) as caught:
        _schedule(tmp_path, body)
    lines = str(caught.value).splitlines()
    where = str(tmp_path / "schedule.yaml")
    assert lines[0] == f"{where}:1:11: timezone 'Mars/Olympus' is not a known time zone"
    text = "\n".join(lines)
    assert f"{where}:5:13: a time of day is written HH:MM" in text
    assert f"{where}:6:13: missed must be 'skip' or 'run_once'" in text
    assert f"{where}:7:5: round: unknown key 'colour'" in text
    assert f"{where}:9:14: mission file 'nowhere.yaml' not found" in text
    assert f"{where}:8:5: a round recurs by exactly one of" in text


def test_a_schedule_that_is_a_folder_is_named_a_schedule(tmp_path: Path) -> None:
    with pytest.raises(MissionError) as info:
        load_schedule(tmp_path)
    message = info.value.diagnostics[0].message
    assert message == f"cannot read schedule file '{tmp_path}': a folder, not a file"


def test_eva_watch_rejects_a_bad_schedule_with_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"rounds:\n  - name: p\n    mission: {PATROL}\n    every_minutes: 0\n")
    result = eva("watch", "--schedule", str(bad), "--report", str(tmp_path / "r"))
    assert result.returncode == 2
    assert f"{bad}:4:20: every_minutes must be a whole number from 1" in result.stderr
    assert "Traceback" not in result.stderr
    # a round whose parameters the mission refuses is bad input too, named by the round
    # and pinned at the value (it read "--param laps", and the user gave no --param), for
    # every such round at once
    bad.write_text(
        f"rounds:\n  - name: p\n    mission: {PATROL}\n    params: {{laps: x}}\n"
        f"    every_minutes: 5\n  - name: q\n    mission: {PATROL}\n"
        "    params: {nope: 1}\n    every_minutes: 5\n"
    )
    result = eva("watch", "--schedule", str(bad), "--report", str(tmp_path / "r"))
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        f"{bad}:4:20: round 'p': params.laps: 'laps' must be an integer, got 'x'",
        f"{bad}:8:20: round 'q': params.nope: the mission has no parameter 'nope' "
        "(parameters: route, laps, battery_low, charge_to, comms_timeout)",
    ]


def test_times_of_day_follow_the_time_zone_across_daylight_saving(tmp_path: Path) -> None:
    schedule = _schedule(
        tmp_path,
        "timezone: Europe/Oslo\nrounds:\n" + _round("    times: ['08:00', '14:30']\n"),
    )
    rnd = schedule.rounds[0]
    before = datetime(2027, 3, 27, 0, 0, tzinfo=timezone.utc)
    found = rnd.occurrences(schedule.tz, before, before, before + timedelta(days=2))
    # 28 March 2027: Oslo goes from UTC+1 to UTC+2
    assert [t.isoformat() for t in found] == [
        "2027-03-27T07:00:00+00:00",
        "2027-03-27T13:30:00+00:00",
        "2027-03-28T06:00:00+00:00",
        "2027-03-28T12:30:00+00:00",
    ]


def test_every_minutes_counts_elapsed_time_across_daylight_saving(tmp_path: Path) -> None:
    schedule = _schedule(
        tmp_path, "timezone: Europe/Oslo\nrounds:\n" + _round("    every_minutes: 30\n")
    )
    rnd = schedule.rounds[0]
    # 25 October 2026, 01:00 UTC: Oslo goes from UTC+2 back to UTC+1 (local 03:00 -> 02:00)
    start = datetime(2026, 10, 24, 23, 0, tzinfo=timezone.utc)
    found = rnd.occurrences(schedule.tz, start, start, start + timedelta(hours=4))
    assert [t.strftime("%H:%M") for t in found] == [
        *("23:30", "00:00", "00:30", "01:00", "01:30", "02:00", "02:30", "03:00")
    ]  # counted on local wall time, 01:00 and 01:30 UTC were missing


def test_a_round_at_a_clock_start_with_a_fraction_of_a_second_is_due(tmp_path: Path) -> None:
    schedule = _schedule(tmp_path, "rounds:\n" + _round("    every_minutes: 5\n"))
    start = T0 + timedelta(microseconds=389556)
    found = schedule.rounds[0].occurrences(
        schedule.tz, start, start - timedelta(microseconds=1), start + timedelta(seconds=1)
    )
    assert found == [start]  # dateutil's rrule cut the anchor to whole seconds: none


def test_weekdays_limit_a_round(tmp_path: Path) -> None:
    schedule = _schedule(
        tmp_path, "rounds:\n" + _round("    times: ['09:00']\n    weekdays: [sat, sun]\n")
    )
    monday = datetime(2026, 12, 14, tzinfo=timezone.utc)
    found = schedule.rounds[0].occurrences(schedule.tz, monday, monday, monday + timedelta(days=7))
    assert [t.strftime("%a %H:%M") for t in found] == ["Sat 09:00", "Sun 09:00"]


def test_a_round_is_never_queued_twice(tmp_path: Path) -> None:
    schedule = _schedule(
        tmp_path, "rounds:\n" + _round("    every_minutes: 10\n    window_minutes: 60\n")
    )
    scheduler = Scheduler(schedule, T0)
    for minutes in range(0, 35, 5):  # the robot is busy: nothing is started
        scheduler.plan(T0 + timedelta(minutes=minutes))
        scheduler.next_run(T0 + timedelta(minutes=minutes), {"*": "lockdown"})
    queued = scheduler.pending("patrol")
    assert len(queued) == 1 and queued[0]["delayed"][0]["reason"] == "lockdown"
    skipped = [r for r in scheduler.runs if r["outcome"] == "skipped"]
    assert len(skipped) == 3 and all(r["skipped"].startswith("already_queued") for r in skipped)
    run = scheduler.next_run(T0 + timedelta(minutes=35), {})
    assert run is queued[0]
    scheduler.start(run, T0 + timedelta(minutes=35))
    scheduler.plan(T0 + timedelta(minutes=40))  # an occurrence while it runs
    assert scheduler.runs[-1]["skipped"].startswith("already_running")


def test_missed_runs_follow_the_policy(tmp_path: Path) -> None:
    body = "rounds:\n" + _round("    every_minutes: 10\n    window_minutes: 5\n    missed: skip\n")
    body += _round("    every_minutes: 10\n    window_minutes: 5\n    missed: run_once\n", "once")
    scheduler = Scheduler(_schedule(tmp_path, body), T0)
    scheduler.plan(T0 - timedelta(minutes=1))
    # the watcher was down for over an hour: 06:00 to 07:00 were missed, windows and all
    scheduler.plan(T0 + timedelta(minutes=66))
    by_round = {
        name: [r for r in scheduler.runs if r["round"] == name] for name in ("patrol", "once")
    }
    assert [r["outcome"] for r in by_round["patrol"]] == ["skipped"] * 7
    assert all("missed" in r["skipped"] for r in by_round["patrol"])
    once = by_round["once"]
    assert [r["outcome"] for r in once] == ["skipped"] * 6 + ["queued"]
    assert once[-1]["late"] and once[-1]["scheduled"] == "2026-12-14T07:00:00+00:00"
    assert "run_once" in once[0]["skipped"]


def test_blackout_and_battery_delay_then_the_window_ends(tmp_path: Path) -> None:
    body = "rounds:\n" + _round(
        "    every_minutes: 60\n    window_minutes: 20\n"
        "    blackouts: [{from: '07:00', to: '07:10'}]\n"
    )
    scheduler = Scheduler(_schedule(tmp_path, body), T0)
    scheduler.plan(T0 + timedelta(minutes=60))  # 07:00, in the blackout
    assert scheduler.next_run(T0 + timedelta(minutes=61), {}) is None
    assert scheduler.next_run(T0 + timedelta(minutes=71), {"patrol": "battery: 0.3"}) is None
    assert scheduler.next_run(T0 + timedelta(minutes=81), {"patrol": "battery: 0.3"}) is None
    run = scheduler.runs[-1]
    assert [d["reason"] for d in run["delayed"]] == ["blackout", "battery: 0.3"]
    assert run["outcome"] == "skipped"
    assert run["skipped"] == "launch window ended while delayed: battery: 0.3"


def test_a_round_that_can_never_start_is_refused(tmp_path: Path) -> None:
    never = "    times: ['23:30']\n    blackouts: [{from: '23:00', to: '01:00'}]\n"
    with pytest.raises(MissionError) as info:
        _schedule(tmp_path, "rounds:\n" + _round(never))
    (diagnostic,) = info.value.diagnostics
    assert diagnostic.message.startswith("round 'patrol' can never start: each of its times")
    assert (diagnostic.line, diagnostic.col) == (2, 5)
    # a launch window that outlasts the blackout lets it start late: fine
    assert _schedule(tmp_path, "rounds:\n" + _round(never + "    window_minutes: 120\n"))


def test_higher_priority_starts_first(tmp_path: Path) -> None:
    body = "rounds:\n" + _round("    every_minutes: 60\n    priority: 1\n", "low")
    body += _round("    every_minutes: 60\n    priority: 5\n", "high")
    scheduler = Scheduler(_schedule(tmp_path, body), T0)
    scheduler.plan(T0 + timedelta(minutes=60))
    run = scheduler.next_run(T0 + timedelta(minutes=60), {})
    assert run is not None and run["round"] == "high"
    low = scheduler.pending("low")[0]
    assert low["delayed"][0]["reason"].startswith("busy")


def test_state_file_is_replaced_whole(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    assert load_state(path) is None
    clock = {"epoch": "2026-12-14T06:00:00+00:00", "now": "2026-12-14T06:05:00+00:00"}
    clock["anchor"] = clock["epoch"]
    save_state(path, {"clock": clock, "lockdown": {"active": True}})
    assert load_state(path)["lockdown"] == {"active": True}
    assert [p.name for p in tmp_path.iterdir()] == ["state.json"]  # no temporary left
    path.write_text('{"version": 1,\n  "lockdown": }')
    with pytest.raises(StateError, match=r"state.json:2:15: not a watch state"):
        load_state(path)
    path.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe")
    with pytest.raises(StateError, match=r"state.json: not a watch state \(not a text file\)"):
        load_state(path)


@pytest.mark.parametrize(
    ("state", "problem"),
    [
        ({"clock": {}}, "'clock.epoch' is not a date and time"),
        ({}, "'clock' is missing"),
        ({"clock": {"epoch": "x", "now": "y", "anchor": "z"}}, "'clock.epoch'"),
        ({"clock": dict.fromkeys(("epoch", "now", "anchor"), "2026-12-14T06:00:00Z"),
          "alerts": {}}, "'alerts' has the wrong type"),
    ],
)  # fmt: skip
def test_a_state_file_a_restart_cannot_use_is_refused(
    tmp_path: Path, state: dict, problem: str
) -> None:
    path = tmp_path / "state.json"
    path.write_text(json.dumps({"version": 1, **state}))
    with pytest.raises(StateError, match=re.escape(f"state.json: not a watch state ({problem}")):
        load_state(path)


def test_a_state_file_that_cannot_be_written_is_one_alert(tmp_path: Path) -> None:
    from eva_missions.unattended import UnattendedWatcher

    seen: list[tuple[str, ...]] = []
    watcher = UnattendedWatcher.__new__(UnattendedWatcher)  # only what save() uses
    watcher.state_path = tmp_path / "state.json"
    watcher.backend = SimpleNamespace(time=0.0)  # type: ignore[assignment]
    watcher._save_failed = False
    watcher._state = lambda: {"clock": {}, "webhook": []}  # type: ignore[method-assign]
    watcher._alert = lambda kind, message, **_: seen.append((kind, message))  # type: ignore
    watcher._event = lambda kind, **_: seen.append((kind,))  # type: ignore[method-assign]
    watcher.state_path.mkdir()  # in the way: the rename fails as on a full disk
    watcher.save()
    watcher.save()
    assert seen == [("state_write_failed", f"cannot write {watcher.state_path}: Is a directory")]
    watcher.state_path.rmdir()
    watcher.save()
    assert seen[-1] == ("state_write_recovered",) and watcher.state_path.is_file()


def test_homing_needs_intervention_after_failures_and_clears_when_home() -> None:
    homing = Homing(attempts=3)
    homing.go("lockdown", 1.0, now=0.0)
    assert [homing.failed(t, "unreachable") for t in (1.0, 20.0, 50.0)] == [False, False, True]
    assert homing.intervention_needed and homing.retry_at == 50.0 + 40.0
    assert not homing.due(60.0) and homing.due(90.0)  # back-off, then it tries again
    assert homing.failed(100.0, "unreachable") is False  # one alert, not one per failure
    assert homing.verified() is True and not homing.intervention_needed


class _Receiver(BaseHTTPRequestHandler):
    received: list[dict] = []
    fail_first = 1

    def do_POST(self) -> None:  # noqa: N802 (the http.server API)
        body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
        type(self).received.append(body)
        failing = len(type(self).received) <= type(self).fail_first
        self.send_response(500 if failing else 200)
        self.end_headers()

    def log_message(self, *args) -> None:
        pass


def test_webhook_posts_each_alert_and_retries() -> None:
    server = HTTPServer(("127.0.0.1", 0), _Receiver)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        hook = Webhook(f"http://127.0.0.1:{server.server_port}/alerts", backoff_s=0.05)
        alerts = Alerts(on_new=hook.send)
        alerts.raise_alert("lockdown", "lockdown ordered", "2026-12-14T06:00:00+00:00", 1.0)
        hook.close()
    finally:
        server.shutdown()
        server.server_close()
    assert [r["alert"]["kind"] for r in _Receiver.received] == ["lockdown", "lockdown"]
    assert hook.log == [{"id": 1, "attempts": 2, "ok": True, "error": None}]
    assert alerts.acknowledge(None, "local:op", "t") == [1] and not alerts.open()
    with pytest.raises(KeyError):
        alerts.acknowledge(7, "local:op", "t")


def test_an_alert_still_undelivered_when_the_watch_ends_is_logged_so() -> None:
    from eva_missions.transport.session import free_loopback_endpoint

    port = int(free_loopback_endpoint().rsplit(":", 1)[1])  # nothing listens there
    hook = Webhook(f"http://127.0.0.1:{port}/", backoff_s=1.0)
    alerts = Alerts(on_new=hook.send)
    alerts.raise_alert("lockdown", "first", "2026-12-14T06:00:00+00:00", 1.0)
    alerts.raise_alert("lockdown", "second", "2026-12-14T06:00:01+00:00", 2.0)
    hook.close(timeout_s=0.5)  # the first is between tries, the second queued
    assert [(d["id"], d["ok"], d["error"]) for d in hook.log] == [
        (1, False, "watch ended first"),
        (2, False, "watch ended first"),
    ]


def test_webhook_url_is_checked() -> None:
    with pytest.raises(ValueError, match="expected an http"):
        Webhook("ftp://example/x")
    # urllib's own refusals, named as --webhook's (they were a bare "Invalid IPv6 URL")
    for url, why in (("http://[::1", "Invalid IPv6 URL"), ("http://h:99999/", "Port out of")):
        with pytest.raises(ValueError, match=rf"--webhook '{re.escape(url)}': not a URL \({why}"):
            Webhook(url)
