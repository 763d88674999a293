"""eva console without a browser: bad arguments, the token, origin and host guards, the
API over a real simulator, and the map and gas conversions."""

from __future__ import annotations

import base64
import itertools
import json
import math
import socket
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
import websockets.sync.client
from conftest import VG12, SimProcess, eva, wait_until
from test_console_browser import ConsoleProcess

from eva_missions.console.hub import gas_map_of, world_and_map
from eva_missions.console.server import to_json
from eva_missions.gridmap import GridMap


def request(
    url: str, body: dict | None = None, headers: dict[str, str] | None = None
) -> tuple[int, bytes, dict[str, str]]:
    data = None if body is None else json.dumps(body).encode()
    headers = {
        **({"Content-Type": "application/json"} if body is not None else {}),
        **(headers or {}),
    }
    req = urllib.request.Request(url, data=data, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=10) as response:
            return (
                response.status,
                response.read(),
                {k.lower(): v for k, v in response.headers.items()},
            )
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read(), {k.lower(): v for k, v in exc.headers.items()}


@pytest.fixture(scope="module")
def sim() -> Iterator[SimProcess]:
    process = SimProcess(VG12, "1")
    yield process
    process.stop()


@pytest.fixture(scope="module")
def loopback(sim: SimProcess) -> Iterator[ConsoleProcess]:
    console = ConsoleProcess(sim.endpoint)
    yield console
    console.stop()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--http", "nonsense"), "--http 'nonsense': expected HOST:PORT"),
        (("--http", "127.0.0.1:99999"), "expected HOST:PORT"),
        (("--token", "short"), "--token must be at least 16 characters"),
        (("--token", "\u00e9" * 16), "--token must be printable ASCII without spaces"),
        (("--cert", "cert.pem"), "--cert and --key go together"),
        (("--cert", "nope.pem", "--key", "nope.key"), "--cert 'nope.pem': no such file"),
        (("--connect", "127.0.0.1"), "must look like tcp/127.0.0.1:7447"),
        (("--robot", "Bad-Name"), "robot name 'Bad-Name'"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(args: tuple[str, ...], message: str) -> None:
    result = eva("console", *args, timeout=30)
    assert result.returncode == 2, result.stderr
    assert message in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1, result.stderr


def test_a_busy_port_is_a_clear_error(loopback: ConsoleProcess) -> None:
    address = loopback.base.split("//")[1]
    result = eva("console", "--http", address, timeout=30)
    assert result.returncode == 2 and f"--http {address}" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr


def test_the_api_serves_world_map_camera_and_refuses_bad_commands(
    loopback: ConsoleProcess,
) -> None:
    base = loopback.base
    alive = {"robot": "eva", "backend_alive": True, "executive_alive": False}

    def listed() -> bool:  # the console lists a robot once it has heard its backend
        status, body, _ = request(f"{base}/api/robots")
        return status == 200 and alive in json.loads(body)["robots"]

    assert wait_until(listed, 10.0)
    status, body, _ = request(f"{base}/api/robots/eva/world")
    world = json.loads(body)
    assert status == 200 and world["map"]["resolution"] == 0.05 and "data" not in world["map"]
    status, png, _ = request(f"{base}/api/robots/eva/map.png")
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert image.shape == (world["map"]["height"], world["map"]["width"])
    status, jpeg, headers = request(f"{base}/api/robots/eva/camera/rgb.jpg")
    frame = json.loads(headers["x-eva-frame"])
    assert status == 200 and jpeg.startswith(b"\xff\xd8") and frame["width"] > 0
    assert request(f"{base}/api/robots/eva/camera/uv.jpg")[0] == 404
    assert request(f"{base}/api/robots/eva/command/explode", {})[0] == 404
    for x in ("a", "1", True):  # JSON numbers only: float() took true as 1
        status, body, _ = request(f"{base}/api/robots/eva/command/goto", {"x": x, "y": 0})
        assert status == 400 and b"x must be a number" in body, x
    status, body, _ = request(
        f"{base}/api/robots/eva/command/answer", {"text": "yes", "qid": {"a": 1}}
    )
    assert status == 400 and b"qid must be a string" in body
    status, body, _ = request(
        f"{base}/api/robots/eva/command/goto", {"x": 1, "y": 0, "replace": "yes"}
    )
    assert status == 400 and b"replace must be true or false" in body
    status, body, _ = request(f"{base}/api/robots/eva/command/answer", {"text": "x" * 70000})
    assert status == 413 and b"at most" in body
    status, body, _ = request(f"{base}/api/robots/eva/command/answer", {"text": " "})
    assert status == 400 and b"non-empty" in body
    status, body, _ = request(f"{base}/api/robots/Eva!/command/pause", {})
    assert status == 400 and b"robot name" in body
    # no executive behind a bare simulator: 503, and the message says what is missing
    status, body, _ = request(f"{base}/api/robots/eva/command/pause", {})
    assert status == 503 and b"no mission answers for robot 'eva'" in body, body
    # JSON nested past the parser's depth is a bad body, not a server error
    raw = urllib.request.Request(
        f"{base}/api/robots/eva/command/pause",
        data=b"[" * 50000,
        headers={"Content-Type": "application/json"},
    )
    with pytest.raises(urllib.error.HTTPError) as deep:
        urllib.request.urlopen(raw, timeout=10)
    assert deep.value.code == 400
    # a page asking for a robot nobody runs does not add it to every page's selector
    ws = base.replace("http", "ws") + "/ws?robot=zzbogus"
    with websockets.sync.client.connect(ws, open_timeout=10) as link:
        first = json.loads(link.recv(timeout=10))
        assert first["type"] == "robots" and "zzbogus" not in str(first["robots"])
        link.send("[" * 100000)  # ignored: the link stays up
        link.send(json.dumps({"type": "select", "robot": "eva"}))
        assert _until(link, "snapshot")["robot"] == "zzbogus"  # the first welcome's
        assert _until(link, "snapshot")["robot"] == "eva"  # the selected robot's
    robots = json.loads(request(f"{base}/api/robots")[1])["robots"]
    assert [r["robot"] for r in robots] == ["eva"]


def test_a_command_the_mission_refuses_is_409(sim: SimProcess, loopback: ConsoleProcess) -> None:
    from eva_missions.monitor import open_tool_session
    from eva_missions.transport.rpc import reply_error

    # stands in for an executive with no open question (its ControlServer refuses so)
    sim.wait_listening()  # (this test may be a worker's first: the simulator still starts)
    with open_tool_session(sim.endpoint, mode="client") as session:
        queryable = session.declare_queryable(
            "eva/eva/mission/answer", lambda query: reply_error(query, "no open question")
        )
        try:
            answer = f"{loopback.base}/api/robots/eva/command/answer"
            status, body = 0, b""

            def refused() -> bool:
                nonlocal status, body
                status, body, _ = request(answer, {"text": "yes"})
                return status != 503  # until the console's session hears the queryable

            assert wait_until(refused, 10.0)
            assert status == 409 and b"no open question" in body, (status, body)
        finally:
            queryable.undeclare()


def test_cross_origin_rebinding_and_form_posts_are_refused(loopback: ConsoleProcess) -> None:
    url = f"{loopback.base}/api/robots/eva/command/pause"
    status, body, _ = request(url, {}, {"Origin": "http://evil.example"})
    assert status == 403 and b"cross-origin" in body
    status, body, _ = request(url, {}, {"Host": "evil.example"})
    assert status == 403 and b"not loopback" in body
    req = urllib.request.Request(url, data=b"a=1", headers={"Content-Type": "text/plain"})
    with pytest.raises(urllib.error.HTTPError) as refused:
        urllib.request.urlopen(req, timeout=10)
    assert refused.value.code == 415
    ws = loopback.base.replace("http", "ws") + "/ws"
    with pytest.raises(websockets.exceptions.InvalidStatus):
        websockets.sync.client.connect(ws, origin="http://evil.example", open_timeout=10)
    with websockets.sync.client.connect(ws, open_timeout=10) as link:  # same origin: served
        assert json.loads(link.recv(timeout=10))["type"] == "robots"


def test_a_non_loopback_address_needs_the_printed_token(sim: SimProcess) -> None:
    console = ConsoleProcess(sim.endpoint, host="0.0.0.0")
    try:
        assert "token=" in console.url
        token = console.url.split("token=")[1]
        base = console.base.replace("0.0.0.0", "127.0.0.1")
        assert request(f"{base}/")[0] == 200  # the page itself holds no secret
        url = f"{base}/api/robots/eva/command/pause"
        assert request(url, {})[0] == 401
        assert request(url, {}, {"Authorization": "Bearer wrong-token-wrong-token"})[0] == 401
        assert request(f"{base}/api/robots")[0] == 401
        # a token that is not ASCII is a wrong token, not a server error
        assert request(url, {}, {"X-Eva-Token": "\u00e9" * 20})[0] == 401
        # with the token the request is carried out (503: no executive behind the sim)
        assert request(url, {}, {"Authorization": f"Bearer {token}"})[0] == 503
        assert request(f"{base}/api/robots?token={token}")[0] == 200
        with pytest.raises(websockets.exceptions.InvalidStatus):
            websockets.sync.client.connect(f"{base.replace('http', 'ws')}/ws", open_timeout=10)
        ws = f"{base.replace('http', 'ws')}/ws?token={token}"
        with websockets.sync.client.connect(ws, open_timeout=10) as link:
            assert json.loads(link.recv(timeout=10))["type"] == "robots"
    finally:
        console.stop()


def test_the_wire_map_gives_the_picture_and_a_view_of_its_known_part() -> None:
    grid = GridMap.load(VG12.parent / "map.yaml")
    wire = {
        "map": {
            "resolution": grid.resolution,
            "origin": [*grid.origin, 0.0],
            "width": grid.width,
            "height": grid.height,
            "encoding": "png",
            "data": base64.b64encode(grid.to_png()).decode(),
        },
        "dock": [1.0, 2.0, 0.0],
        "v": 1,
    }
    world, png = world_and_map(wire)
    assert world["dock"] == [1.0, 2.0, 0.0] and "v" not in world and "data" not in world["map"]
    back = GridMap.from_wire({**wire["map"], "data": base64.b64encode(png).decode()})
    assert np.array_equal(back.grid, grid.grid) and back.origin == grid.origin
    # the view holds every known cell, with half a metre around it, and little else
    xmin, xmax, ymin, ymax = world["map"]["view"]
    known_x, known_y = grid.cell_to_world(*np.nonzero(grid.known)[::-1])
    assert xmin < known_x.min() - 0.4 and xmax > known_x.max() + 0.4
    assert ymin < known_y.min() - 0.4 and ymax > known_y.max() + 0.4
    assert xmax - xmin < known_x.max() - known_x.min() + 1.2
    for bad, message in (
        ({**wire["map"], "encoding": "jpeg"}, "encoding"),
        ({**wire["map"], "data": "!!"}, "base64"),
        (str(VG12.parent / "map.yaml"), "wire form"),
    ):
        with pytest.raises(ValueError, match=message):
            world_and_map({"map": bad})


def test_the_gas_map_finds_a_synthetic_source() -> None:
    rng = np.random.default_rng(1)
    xy = rng.uniform(-1.5, 1.5, size=(400, 2))
    level = 40.0 * np.maximum(0.0, 1.0 - np.hypot(xy[:, 0] - 0.5, xy[:, 1] + 0.3) / 1.2)
    record = gas_map_of(np.column_stack([xy, level + rng.normal(0, 0.3, len(xy))]))
    assert record["readings"] == 400 and record["max"] > 20
    assert math.dist(record["source"], (0.5, -0.3)) < 0.2
    assert len(record["mean"]) > 10 and len(record["mean"][0]) > 10


def test_json_for_the_page_has_no_nan() -> None:
    text = to_json({"feedback": {"remaining": math.nan, "ok": [1.0, math.inf]}})
    assert json.loads(text) == {"feedback": {"remaining": None, "ok": [1.0, None]}}


def open_ws(url: str):
    """A WebSocket client that buffers every message (as a page reads them all)."""
    return websockets.sync.client.connect(url, open_timeout=10, max_queue=None)


def _until(link, kind: str, timeout_s: float = 10.0) -> dict:
    """The next message of ``kind`` on a console WebSocket."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        message = json.loads(link.recv(timeout=timeout_s))
        if message["type"] == kind:
            return message
    raise AssertionError(f"no {kind} message within {timeout_s} s")


def test_one_page_drives_at_a_time_and_leaving_releases(
    sim: SimProcess, loopback: ConsoleProcess
) -> None:
    from eva_missions.transport.rpc import RpcClient
    from eva_missions.transport.session import open_session

    ws = loopback.base.replace("http", "ws") + "/ws?robot=eva"
    with open_session(connect=[sim.endpoint]) as session:
        rpc = RpcClient(session, 3.0)

        def speed() -> float:
            return rpc.call("eva/eva/srv/state")["velocity"]["linear"]

        with open_ws(ws) as a, open_ws(ws) as b:
            a.send(json.dumps({"type": "takeover", "active": True}))
            assert _until(a, "teleop") == {"type": "teleop", "driving": True, "mine": True}
            assert _until(b, "teleop") == {"type": "teleop", "driving": True, "mine": False}
            b.send(json.dumps({"type": "takeover", "active": True}))  # refused: a drives
            assert _until(b, "teleop")["mine"] is False
            # Commands at 10 Hz, out of bounds: clamped to 0.25; b's are ignored. Read
            # after 1 s, and for up to 5 s more while the commands go on: a loaded CI run
            # read 0.0 once, the dead-man having stopped the robot through a stall.
            speeds = []
            deadline = time.monotonic() + 6.0
            for k in itertools.count():
                a.send(json.dumps({"type": "cmd", "linear": 5.0, "angular": 0.0}))
                b.send(json.dumps({"type": "cmd", "linear": -5.0, "angular": 0.0}))
                time.sleep(0.1)
                if k >= 9:
                    speeds.append(speed())
                    if speeds[-1] > 0.0 or time.monotonic() > deadline:
                        break
            assert 0.0 < speeds[-1] <= 0.25 and all(0.0 <= v <= 0.25 for v in speeds)
            a.close()  # the page went away: the console stops the robot at once
            assert _until(b, "teleop") == {"type": "teleop", "driving": False, "mine": False}
            stopped = time.monotonic() + 0.5
            while speed() != 0.0 and time.monotonic() < stopped:
                time.sleep(0.02)
            assert speed() == 0.0


def test_a_robot_another_tool_drives_is_not_taken_over_from_the_page(
    sim: SimProcess, loopback: ConsoleProcess
) -> None:
    from eva_missions import protocol
    from eva_missions.protocol import Keys
    from eva_missions.transport.errors import BackendMissing
    from eva_missions.transport.rpc import RpcClient
    from eva_missions.transport.session import open_session

    keys = Keys("eva")
    ws = loopback.base.replace("http", "ws") + "/ws?robot=eva"
    sim.wait_listening()
    with open_session(connect=[sim.endpoint]) as session:  # eva teleop, say
        rpc = RpcClient(session, 3.0)

        def drive(seconds: float) -> None:  # a live tool: commands at 10 Hz hold it
            until = time.monotonic() + seconds
            while time.monotonic() < until:
                session.put(keys.cmd_vel, protocol.encode({"linear": 0.0, "angular": 0.0}))
                time.sleep(0.1)

        def taken_over() -> bool:
            session.put(keys.teleop_takeover, protocol.encode({"active": True}))
            try:  # (until this session has linked to the simulator)
                return bool(rpc.call(keys.service("state"))["teleop"])
            except BackendMissing:
                return False

        try:
            assert wait_until(taken_over, 10.0)
            with open_ws(ws) as page:
                drive(1.5)  # the console reads the backend's state every 0.5 s
                page.send(json.dumps({"type": "takeover", "active": True}))
                notice = _until(page, "notice")
                assert notice["text"].startswith("another tool (eva teleop or another console)")
                assert _until(page, "teleop") == {"type": "teleop", "driving": True, "mine": False}
        finally:
            session.put(keys.teleop_takeover, protocol.encode({"active": False}))


def test_mission_events_become_checkpoints_and_photos_on_the_page(
    sim: SimProcess, loopback: ConsoleProcess
) -> None:
    """An executive that publishes its journal events on ``mission/event`` gets its
    checkpoints and photos drawn (the publisher here stands in for that executive)."""
    from eva_missions import protocol
    from eva_missions.monitor import open_tool_session

    events = [
        {
            "t": 1.0,
            "type": "checkpoint_start",
            "node": "route",
            "detail": {"index": 0, "point": [1.0, -2.3]},
        },
        {"t": 5.0, "type": "checkpoint_reached", "node": "route", "detail": {"index": 0}},
        {
            "t": 6.0,
            "type": "checkpoint_start",
            "node": "route",
            "detail": {"index": 1, "point": [2.75, -0.8]},
        },
        {
            "t": 9.0,
            "type": "checkpoint_skipped",
            "node": "route",
            "detail": {"index": 1, "reason": "unreachable"},
        },
        {
            "t": 9.5,
            "type": "photo",
            "node": "photograph",
            "detail": {"photo": "photos/o1.png", "pose": [1.5, -2.0, 0.3], "target": [2.0, -1.7]},
        },
    ]
    with open_tool_session(sim.endpoint, mode="client") as session:
        publisher = session.declare_publisher("eva/eva/mission/event")
        ws = loopback.base.replace("http", "ws") + "/ws?robot=eva"
        with open_ws(ws) as page:
            _until(page, "snapshot")
            deadline = time.monotonic() + 5
            while not publisher.matching_status.matching and time.monotonic() < deadline:
                time.sleep(0.05)  # the console's subscriber reaches the publisher
            for event in events:
                publisher.put(protocol.encode(event))
            first, second = _until(page, "checkpoint"), _until(page, "checkpoint")
            assert first["checkpoint"] == {
                "node": "route",
                "index": 0,
                "point": [1.0, -2.3],
                "state": "current",
            }
            assert second["checkpoint"]["state"] == "visited"
            _until(page, "checkpoint")
            skipped = _until(page, "checkpoint")["checkpoint"]
            assert skipped["state"] == "skipped" and skipped["reason"] == "unreachable"
            assert _until(page, "photo")["photo"]["photo"] == "photos/o1.png"
        with open_ws(ws) as late:  # a page opened later gets them in its snapshot
            snapshot = _until(late, "snapshot")
            assert [c["state"] for c in snapshot["checkpoints"]] == ["visited", "skipped"]
            assert len(snapshot["photos"]) == 1
        publisher.undeclare()


def test_goto_outcome_events_settle_the_click_goal() -> None:
    from eva_missions.console.hub import ClickGoal, Hub

    hub = Hub(session=None, loop=None)  # folding events touches neither
    view = hub.view("eva")
    view.goals = [ClickGoal(1, [1.0, -2.3]), ClickGoal(2, [0.5, 0.5])]
    skipped = {"goal": [0.5, 0.5], "reason": "unreachable"}
    hub._on_event(view, {"type": "goto_skipped", "node": "q", "detail": skipped})
    hub._on_event(view, {"type": "goto_reached", "node": "q", "detail": {"goal": [1.0, -2.3]}})
    assert [(g.state, g.reason) for g in view.goals] == [
        ("reached", None),
        ("failed", "unreachable"),
    ]


def test_replaced_dropped_and_cancelled_click_goals_say_so() -> None:
    from eva_missions.console.hub import ClickGoal, Hub

    hub = Hub(session=None, loop=None)
    view = hub.view("eva")
    first, queued, second, third = (
        ClickGoal(1, [1.0, -2.3], "driving"),
        ClickGoal(2, [2.0, 0.0]),
        ClickGoal(3, [0.5, 0.5]),
        ClickGoal(4, [0.0, 1.0], "driving"),
    )
    view.goals = [first, queued, second, third]
    hub._settle(view, first, {"status": "canceled", "result": {"reason": "canceled"}})
    assert (first.state, first.reason) == ("failed", "canceled")  # before the executive's word
    for kind, goal, reason in (
        ("goto_replaced", [1.0, -2.3], None),
        ("goto_dropped", [2.0, 0.0], "replaced"),
        ("goto_cancelled", [0.0, 1.0], None),
    ):
        detail = {"goal": goal, **({"reason": reason} if reason else {})}
        hub._on_event(view, {"type": kind, "node": "q", "detail": detail})
    assert [(g.state, g.reason) for g in view.goals] == [
        ("replaced", None),
        ("replaced", None),
        ("queued", None),
        ("cancelled", None),
    ]


def test_questions_asked_before_the_console_come_from_the_status() -> None:
    from eva_missions.console.hub import Hub

    hub = Hub(session=None, loop=None)
    view = hub.view("eva")
    open_question = {"qid": "q1", "question": "go?", "options": ["go"], "node": "ask"}
    hub._on_status(view, {"mission": "m", "state": "running", "questions": [open_question]})
    assert view.questions["q1"]["question"] == "go?" and view.questions["q1"]["answer"] is None
    hub._on_status(view, {"mission": "m", "state": "running", "questions": []})
    assert view.questions["q1"]["answer"] == ""  # closed unheard: no longer shown as open


def _line(stream, timeout_s: float = 30.0) -> str:
    """The next line of a child's stream, or "" after ``timeout_s``."""
    import queue
    import threading

    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: lines.put(stream.readline()), daemon=True).start()
    try:
        return lines.get(timeout=timeout_s)
    except queue.Empty:
        return ""


def test_the_console_waits_for_its_endpoint_and_says_so() -> None:
    import subprocess
    import sys

    from conftest import ROOT

    from eva_missions.transport.session import free_loopback_endpoint

    endpoint = free_loopback_endpoint()
    port = int(free_loopback_endpoint().rsplit(":", 1)[1])
    console = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "eva_missions.cli",
            "console",
            "--connect",
            endpoint,
            "--http",
            f"127.0.0.1:{port}",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    sim = None
    try:
        assert _line(console.stderr).startswith(f"eva console: waiting for {endpoint}")
        # while it waits, a browser is refused at once (it was accepted and left hanging)
        with pytest.raises(ConnectionRefusedError):
            socket.create_connection(("127.0.0.1", port), timeout=5).close()
        sim = subprocess.Popen(
            [sys.executable, "-m", "sim_backend", "--listen", endpoint, "--speed", "1"],
            cwd=ROOT,
            stderr=subprocess.DEVNULL,
        )
        assert _line(console.stdout).startswith("eva console: http://127.0.0.1:")
    finally:
        for process in (console, sim):
            if process is not None:
                process.terminate()
                process.wait(10)
        console.stdout.close()
        console.stderr.close()


def test_a_driving_page_that_falls_silent_is_released(loopback: ConsoleProcess) -> None:
    ws = loopback.base.replace("http", "ws") + "/ws?robot=eva"
    with open_ws(ws) as page, open_ws(ws) as watcher:
        page.send(json.dumps({"type": "takeover", "active": True}))
        assert _until(watcher, "teleop")["driving"] is True
        started = time.monotonic()  # no command follows: a frozen or cut-off page
        assert _until(watcher, "teleop", 5.0) == {"type": "teleop", "driving": False, "mine": False}
        assert 1.0 <= time.monotonic() - started <= 3.0
        assert "fell silent" in _until(page, "notice")["text"]


def test_a_failed_camera_call_holds_the_last_frame_for_a_while_then_fails() -> None:
    """A loaded CI run: one camera call timed out, the console answered 502 and the page
    logged an error. A recent frame is served again, marked stale; an old one is not."""
    import asyncio

    from eva_missions.console import hub as hub_module
    from eva_missions.console.hub import ConsoleError, Hub
    from eva_missions.transport.errors import CallTimeout

    png = cv2.imencode(".png", np.zeros((4, 6, 3), np.uint8))[1].tobytes()

    class Rpc:
        fail = False
        timeout_s: float | None = None

        def call_raw(self, key: str, payload: bytes, timeout_s: float) -> tuple[bytes, dict]:
            self.timeout_s = timeout_s
            if self.fail:
                raise CallTimeout(f"{key}: no answer within 3 s")
            return png, {"t": 12.5, "width": 6}

    hub = Hub(session=None, loop=None)
    hub.rpc = Rpc()  # type: ignore[assignment]
    jpeg, meta = asyncio.run(hub.camera("eva", "rgb"))
    assert jpeg.startswith(b"\xff\xd8") and meta == {"t": 12.5, "width": 6}
    assert hub.rpc.timeout_s == hub_module.CAMERA_CALL_S  # type: ignore[attr-defined]
    hub.rpc.fail = True  # type: ignore[attr-defined]

    def age_the_frame(seconds: float) -> None:
        fetched, frame, kept = hub._camera[("eva", "rgb")]
        hub._camera[("eva", "rgb")] = (fetched - seconds, frame, kept)

    age_the_frame(1.0)  # past the reuse of a fresh frame, within the stale limit
    held, meta = asyncio.run(hub.camera("eva", "rgb"))
    assert held == jpeg and meta["t"] == 12.5 and "no answer" in meta["stale"]
    age_the_frame(hub_module.CAMERA_STALE_S)
    with pytest.raises(ConsoleError, match="no answer"):
        asyncio.run(hub.camera("eva", "rgb"))


@pytest.mark.parametrize("content", ["not a certificate\n", ""])
def test_a_cert_or_key_that_is_no_pem_pair_is_a_clear_error(tmp_path: Path, content: str) -> None:
    """Checked before the address is printed or a port bound (it was a traceback)."""
    pem = tmp_path / "both.pem"
    pem.write_text(content)
    result = eva("console", "--cert", str(pem), "--key", str(pem), timeout=30)
    assert result.returncode == 2, result.stderr
    assert "not a PEM certificate and its private key" in result.stderr, result.stderr
    assert "Traceback" not in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert "http" not in result.stdout


def test_request_headers_that_never_end_are_cut_off(loopback: ConsoleProcess) -> None:
    """Slowloris: connections that send a header byte now and then, and never finish,
    are closed HEADER_TIMEOUT_S after they opened; the console serves meanwhile, and an
    open WebSocket is not cut."""
    from eva_missions.console.http_guard import HEADER_TIMEOUT_S

    host, port = loopback.base.split("//", 1)[1].rsplit(":", 1)
    ws = loopback.base.replace("http", "ws") + "/ws"
    with websockets.sync.client.connect(ws, open_timeout=10) as link:
        assert json.loads(link.recv(timeout=10))["type"] == "robots"
        slow = [socket.create_connection((host, int(port)), timeout=10) for _ in range(20)]
        opened = time.monotonic()
        try:
            for sock in slow:
                sock.sendall(b"GET /api/robots HTTP/1.1\r\nHost: 127.0.0.1\r\nX-a: ")
            closed: set[int] = set()
            while len(closed) < len(slow) and time.monotonic() - opened < HEADER_TIMEOUT_S + 5:
                for i, sock in enumerate(slow):
                    if i in closed:
                        continue
                    try:
                        sock.sendall(b"a")
                        sock.settimeout(0.05)
                        if sock.recv(1024) == b"":
                            closed.add(i)
                    except TimeoutError:
                        pass
                    except OSError:  # reset: closed too
                        closed.add(i)
                status, _, _ = request(f"{loopback.base}/api/robots")
                assert status == 200  # served while they hang on
                time.sleep(0.5)
            took = time.monotonic() - opened
        finally:
            for sock in slow:
                sock.close()
        assert len(closed) == len(slow), f"{len(closed)} of {len(slow)} closed"
        assert HEADER_TIMEOUT_S - 0.5 <= took <= HEADER_TIMEOUT_S + 5
        link.send(json.dumps({"type": "hello"}))  # the WebSocket outlived the deadline
        assert link.recv(timeout=10)
