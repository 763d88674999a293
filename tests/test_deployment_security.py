"""Across machines, secured (docs/deployment.md): the deploy/ files as written, on loopback.

One site per worker: a platform router and an onshore router (``eva router``, TLS, user
dictionaries, access control), the simulator as robot ``eva`` and an executive, each a
zenoh client of the platform router, and operator tools connecting to the onshore router.
The certificates are made by ``deploy/make-certs.sh`` (the documented openssl commands).
Every process is a child process; every wait has a timeout.
"""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import zenoh

from eva_missions.transport import config_file, json5
from eva_missions.transport.session import build_config, free_loopback_endpoint
from tests.conftest import ROOT, STALL_GRACE, wait_until

pytestmark = [
    pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl for certificates"),
    pytest.mark.xdist_group("deployment_security"),
]

DEPLOY = ROOT / "deploy"
REFUSED_WITHIN_S = 15.0  # the client's 5 s link timeout, the interpreter, a loaded machine
MISSION = """\
mission: remote_goals
description: Wait for goals sent with eva goto.
root:
  goto_queue: {idle_s: 600}
"""


def tls(endpoint: str) -> str:
    return endpoint.replace("tcp/", "tls/", 1)


class Site:
    """The processes of a platform and its onshore control room, on loopback ports."""

    def __init__(self, root: Path) -> None:
        self.root = root
        self.deploy = root / "deploy"
        self.report = root / "report"
        self.platform = tls(free_loopback_endpoint())
        self.onshore = tls(free_loopback_endpoint())
        self.processes: dict[str, subprocess.Popen[str]] = {}

    def file(self, name: str) -> str:
        return str(self.deploy / name)

    def start(self, name: str, *args: str) -> subprocess.Popen[str]:
        log = (self.root / f"{name}.log").open("w")
        process = subprocess.Popen(
            [sys.executable, "-m", "eva_missions.cli", *args],
            cwd=ROOT,
            stdout=log,
            stderr=subprocess.STDOUT,
            text=True,
        )
        log.close()
        self.processes[name] = process
        return process

    def log(self, name: str) -> str:
        path = self.root / f"{name}.log"
        return path.read_text() if path.exists() else ""

    def journal(self) -> list[dict[str, Any]]:
        path = self.report / "events.jsonl"
        text = path.read_text() if path.exists() else ""
        return [json.loads(line) for line in text.splitlines() if line.strip()]

    def events(self, kind: str) -> list[dict[str, Any]]:
        return [event for event in self.journal() if event.get("type") == kind]

    def tool(self, *args: str, config: str = "operator.json5") -> subprocess.Popen[str]:
        """An operator tool on the onshore router, not waited for."""
        return subprocess.Popen(
            [sys.executable, "-m", "eva_missions.cli", *args, "--robot", "eva"]
            + ["--connect", self.onshore]
            + (["--zenoh-config", self.file(config)] if config else []),
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )

    def stop(self) -> dict[str, int | None]:
        """SIGTERM to each process, newest first; their exit statuses."""
        codes: dict[str, int | None] = {}
        for name, process in reversed(list(self.processes.items())):
            if process.poll() is None:
                process.send_signal(signal.SIGTERM)
            try:
                codes[name] = process.wait(10)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()
                codes[name] = None
        return codes


def finish(process: subprocess.Popen[str], timeout: float) -> tuple[int | None, str, str, float]:
    """Wait for a tool; (exit status, stdout, stderr, seconds); killed past ``timeout``."""
    started = time.monotonic()
    try:
        out, err = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
        return None, out, err, time.monotonic() - started
    return process.returncode, out, err, time.monotonic() - started


def make_site_files(deploy: Path) -> None:
    """deploy/ copied, its certificates made, and the clients the tests add: one without
    credentials, one with a wrong password, one without the CA, the second robot."""
    shutil.copytree(DEPLOY, deploy)
    for name in ("platform-router", "onshore-router"):
        subprocess.run(
            ["sh", str(deploy / "make-certs.sh"), str(deploy / "certs"), name]
            + ["localhost", "127.0.0.1"],
            check=True,
            capture_output=True,
            timeout=60,
        )
    operator = (deploy / "operator.json5").read_text()
    (deploy / "wrong-password.json5").write_text(operator.replace("CHANGE-ME-alice", "guess"))
    no_ca = operator.replace('link: { tls: { root_ca_certificate: "certs/ca.pem" } },', "")
    assert no_ca != operator
    (deploy / "no-ca.json5").write_text(no_ca)
    (deploy / "no-credentials.json5").write_text(
        '{mode: "client", transport: {link: {tls: {root_ca_certificate: "certs/ca.pem"}}}}'
    )
    (deploy / "robot-ada.json5").write_text(
        (deploy / "robot-eva.json5").read_text().replace("eva", "ada")
    )
    (deploy / "remote_goals.yaml").write_text(MISSION)


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Site]:
    site = Site(tmp_path_factory.mktemp("site"))
    make_site_files(site.deploy)
    try:
        site.start(
            "platform-router",
            *("router", "--listen", site.platform),
            *("--zenoh-config", site.file("platform-router.json5")),
        )
        site.start(
            "onshore-router",
            *("router", "--listen", site.onshore, "--connect", site.platform),
            *("--zenoh-config", site.file("onshore-router.json5")),
        )
        for name in ("platform-router", "onshore-router"):
            assert wait_until(lambda n=name: "listening on" in site.log(n), 30), site.log(name)
        site.start(
            "robot",
            *("sim", "--robot", "eva", "--speed", "2", "--connect", site.platform),
            *("--zenoh-config", site.file("robot-eva.json5")),
        )
        site.start(
            "executive",
            *("run", site.file("remote_goals.yaml"), "--robot", "eva"),
            *("--connect", site.platform, "--control", "none", "--report", str(site.report)),
            *STALL_GRACE,
            *("--zenoh-config", site.file("executive-eva.json5")),
        )
        assert wait_until(lambda: site.events("skill_start"), 60), site.log("executive")
        yield site
    finally:
        codes = site.stop()
        assert codes.get("platform-router") == 0, site.log("platform-router")
        assert codes.get("onshore-router") == 0, site.log("onshore-router")
        assert "eva router: stopped" in site.log("platform-router")


def status(site: Site, config: str = "operator.json5") -> dict[str, Any]:
    code, out, err, _ = finish(site.tool("status", config=config), 30)
    assert code == 0, err
    answer: dict[str, Any] = json.loads(out)
    return answer


def test_an_operator_commands_the_robot_through_both_routers(site: Site) -> None:
    before = status(site)
    assert before["mission"] == "remote_goals" and before["state"] == "running"
    code, out, err, _ = finish(site.tool("goto", "0.5", "-0.9"), 30)
    assert code == 0 and "ok=True" in out, err
    reached = lambda: [e for e in site.events("goto_reached") if e["detail"]["goal"] == [0.5, -0.9]]  # noqa: E731
    assert wait_until(reached, 60, step=0.2), site.log("executive")
    pose = status(site)["pose"]
    assert abs(pose[0] - 0.5) < 0.3 and abs(pose[1] + 0.9) < 0.3, pose
    assert abs(pose[0] - before["pose"][0]) + abs(pose[1] - before["pose"][1]) > 0.5


def test_a_client_without_credentials_cannot_command_the_robot(site: Site) -> None:
    """No user, a wrong password, no CA, no TLS, no settings at all: each refused by the
    TLS router, in bounded time, with one line; the robot never gets the goal."""
    goal = ("goto", "1.25", "-0.45")
    tools = {
        "no credentials": site.tool(*goal, config="no-credentials.json5"),
        "wrong password": site.tool(*goal, config="wrong-password.json5"),
        "no CA": site.tool(*goal, config="no-ca.json5"),
        "no settings": site.tool(*goal, config=""),
    }
    tcp = subprocess.Popen(  # plain tcp to the TLS port, with the operator's password
        [sys.executable, "-m", "eva_missions.cli", *goal, "--connect"]
        + [site.onshore.replace("tls/", "tcp/"), "--zenoh-config", site.file("operator.json5")],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    tools["plain tcp"] = tcp
    for name, process in tools.items():
        code, out, err, seconds = finish(process, 2 * REFUSED_WITHIN_S)
        assert code == 1, (name, code, out, err)
        assert seconds < REFUSED_WITHIN_S, (name, seconds)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("eva goto: "), (name, err)
        assert "Traceback" not in err and "CHANGE-ME" not in err + out and "guess" not in err
        if name != "no settings":
            assert "cannot link to" in err and "--zenoh-config" in err, (name, err)
    goals = [e["detail"]["goal"] for e in site.events("goto_received")]
    assert [1.25, -0.45] not in goals


def test_only_operators_may_command(site: Site) -> None:
    """A viewer and a robot are authenticated, yet their commands never arrive."""
    assert status(site, "viewer.json5")["mission"] == "remote_goals"  # viewers may look
    viewer = site.tool("pause", config="viewer.json5")
    robot = subprocess.Popen(  # robot ada's credentials, on the platform router
        [sys.executable, "-m", "eva_missions.cli", "pause", "--robot", "eva"]
        + ["--connect", site.platform, "--zenoh-config", site.file("robot-ada.json5")],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    for name, process in (("viewer", viewer), ("robot ada", robot)):
        code, out, err, seconds = finish(process, 2 * REFUSED_WITHIN_S)
        assert code == 1, (name, out, err)
        assert seconds < REFUSED_WITHIN_S
        assert "access control" in err and len(err.strip().splitlines()) == 1, (name, err)
    assert not site.events("mission_paused")
    assert status(site)["state"] == "running"


def test_a_robot_publishes_only_under_its_own_prefix(site: Site) -> None:
    """Robot ada's session: its own pose gets through; a pose and a takeover forged under
    robot eva's prefix never reach an operator, nor the robot."""
    operator = open_client(site.file("operator.json5"), site.onshore)
    ada = open_client(site.file("robot-ada.json5"), site.platform)
    heard: list[tuple[str, dict[str, Any]]] = []
    subscribers = [
        operator.declare_subscriber(
            key, lambda s: heard.append((str(s.key_expr), json.loads(s.payload.to_bytes())))
        )
        for key in ("eva/*/pose", "eva/*/teleop/takeover")
    ]
    try:
        forged = {"v": 1, "t": 0.0, "x": 9.0, "y": 9.0, "yaw": 0.0, "cov": [0.0] * 9}

        def publish() -> bool:
            ada.put("eva/ada/pose", json.dumps({**forged, "x": 1.0}))
            ada.put("eva/eva/pose", json.dumps(forged))
            ada.put("eva/eva/teleop/takeover", json.dumps({"v": 1, "active": True}))
            return any(key == "eva/ada/pose" for key, _ in heard)

        assert wait_until(publish, 20, step=0.2), "robot ada's own pose never arrived"
        for _ in range(10):  # and some more, now that the routes are known
            publish()
            time.sleep(0.1)
        time.sleep(0.5)
        assert any(key == "eva/eva/pose" for key, _ in heard)  # the real robot's, through
        assert not [m for key, m in heard if key == "eva/eva/pose" and m.get("x") == 9.0]
        assert not [key for key, _ in heard if key.endswith("takeover")]
        assert status(site)["teleop"] is False
    finally:
        for subscriber in subscribers:
            subscriber.undeclare()
        ada.close()
        operator.close()


def open_client(path: str, endpoint: str) -> zenoh.Session:
    """A session of this test process with a deploy/ file; the process's own settings
    (``use_zenoh_config``) stay untouched."""
    return zenoh.open(build_config(config_file.load(path), [], [endpoint]))


# -- the settings file, the router command, the bad input --------------------------------------
def test_json5_reads_zenohs_syntax() -> None:
    text = """// comment
    {mode: 'client', /* block */ a: [1, 2,], "b": {c: +0x1F, d: .5, e: 5., f: -Infinity},
     s: 'it\\'s', n: null,}"""
    value = json5.loads(text)
    assert value["mode"] == "client" and value["a"] == [1, 2]
    assert value["b"] == {"c": 31, "d": 0.5, "e": 5.0, "f": float("-inf")}
    assert value["s"] == "it's" and value["n"] is None
    for bad in ("{a: 1", "{a 1}", "[1 2]", '{"a": "x', "{a: 1, a: 2}", "", "[" * 100):
        with pytest.raises(json5.JSON5Error, match=r"^line \d+ column \d+: "):
            json5.loads(bad)


def test_the_files_mode_applies_to_sessions_that_only_connect(tmp_path: Path) -> None:
    path = tmp_path / "client.json5"
    path.write_text('{mode: "client", transport: {link: {tx: {lease: 5000}}}}')
    settings = config_file.load(str(path))
    mode = lambda c: json.loads(c.get_json("mode"))  # noqa: E731
    assert mode(build_config(settings, [], ["tcp/127.0.0.1:7447"])) == "client"
    assert mode(build_config(settings, ["tcp/127.0.0.1:7447"], [])) == "peer"
    assert mode(build_config(settings, ["tcp/127.0.0.1:7448"], [], mode="router")) == "router"
    config = build_config(settings, [], ["tcp/127.0.0.1:7447"])
    assert json.loads(config.get_json("transport/link/tx/lease")) == 5000
    assert json.loads(config.get_json("scouting/multicast/enabled")) is False  # Eva's, kept
    assert json.loads(config.get_json("connect/timeout_ms")) == 5000  # a client gives up


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (None, "no such file"),
        ("{mode: ", "line 1 column 8: unexpected end of file"),
        ("[1]", "expected an object"),
        ('{connect: {endpoints: ["tcp/10.0.0.1:7447"]}}', "connect/endpoints: give endpoints"),
        ("{transport: {auth: {usrpwd: {user: 'u', password: 424242}}}}", "must be a string"),
        ('{transport: {link: {tls: {root_ca_certificate: "nowhere.pem"}}}}', "cannot read"),
        ("{transport: {auth: {usrpwd: {user: 'u', password: 's3cr3t-pw', bogus: 1}}}}", "bogus"),
    ],
)
def test_a_bad_settings_file_is_one_line_without_secrets(
    tmp_path: Path, text: str | None, message: str
) -> None:
    path = tmp_path / "zenoh.json5"
    if text is not None:
        path.write_text(text)
    result = subprocess.run(
        [sys.executable, "-m", "eva_missions.cli", "status", "--zenoh-config", str(path)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and message in result.stderr, result.stderr
    assert "424242" not in result.stderr and "s3cr3t-pw" not in result.stderr
    assert result.stderr.startswith(f"eva status: --zenoh-config {path}: ")


def test_eva_router_refuses_an_open_listener_and_stops_on_sigterm(tmp_path: Path) -> None:
    def eva(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "eva_missions.cli", *args],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=60,
        )

    for listen in ("tcp/0.0.0.0:7447", "tls/0.0.0.0:7447"):
        result = eva("router", "--listen", listen)
        assert result.returncode == 2 and "reachable from other machines" in result.stderr
    mission = tmp_path / "m.yaml"
    mission.write_text(MISSION)
    result = eva("run", str(mission), "--zenoh-config", str(DEPLOY / "operator.json5"))
    assert result.returncode == 2 and "--connect" in result.stderr, result.stderr
    executive = tmp_path / "executive.json5"
    executive.write_text(
        '{mode: "client", transport: {auth: {usrpwd: {user: "x", password: "y"}}}}'
    )
    result = eva(
        "run", str(mission), "--connect", "tls/127.0.0.1:9", "--zenoh-config", str(executive)
    )
    assert result.returncode == 2 and "--control none" in result.stderr, result.stderr
    endpoint = free_loopback_endpoint()
    log = tmp_path / "router.log"
    with log.open("w") as out:
        router = subprocess.Popen(
            [sys.executable, "-m", "eva_missions.router", "--listen", endpoint],
            cwd=ROOT,
            stdout=out,
            stderr=subprocess.STDOUT,
        )
    try:
        listening = f"eva router: listening on {endpoint}"
        assert wait_until(lambda: listening in log.read_text(), 30), log.read_text()
        router.send_signal(signal.SIGTERM)
        assert router.wait(10) == 0, log.read_text()
        assert log.read_text().rstrip().endswith("eva router: stopped")
    finally:
        if router.poll() is None:
            router.kill()
            router.wait()
