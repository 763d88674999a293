"""Real processes for the ISAR tests and benchmark: mosquitto, ``eva sim``, ``isar-start``.

Everything listens on loopback ports chosen free at start (ISAR 1.34 binds its API to
all interfaces; the tests only talk to 127.0.0.1). Each process is stopped by its own
PID. ``MqttLog`` records every message ISAR publishes under ``isar/#`` (paho-mqtt, which
ISAR brings).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.error
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import Any

ISAR_ID = "eva-test-isar"
ROBOT_NAME = "eva-sim"
STOP_TIMEOUT_S = 15.0
FINAL = ("successful", "partially_successful", "failed", "cancelled")


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_port(port: int, timeout_s: float, process: subprocess.Popen | None = None) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if process is not None and process.poll() is not None:
            raise RuntimeError(f"process exited ({process.returncode}) before port {port} opened")
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                return
        except OSError:
            time.sleep(0.05)
    raise TimeoutError(f"nothing listens on 127.0.0.1:{port} after {timeout_s:g} s")


def stop(process: subprocess.Popen | None, sig: int = signal.SIGTERM) -> None:
    """Stop one process we started, by its PID; kill it if it does not go in time."""
    if process is None or process.poll() is not None:
        return
    process.send_signal(sig)
    try:
        process.wait(STOP_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(STOP_TIMEOUT_S)


def isar_available() -> str | None:
    """Why the ISAR tests cannot run here, or None (isar and mosquitto installed)."""
    try:
        import isar  # noqa: F401
        import paho.mqtt.client  # noqa: F401
    except ImportError as exc:
        return f"isar is not installed ({exc}); pip install -e '.[isar]'"
    if shutil.which("mosquitto") is None and not Path("/usr/sbin/mosquitto").exists():
        return "mosquitto is not installed (tools/install-test-deps)"
    return None


class Mosquitto:
    def __init__(self, folder: Path) -> None:
        self.port = free_port()
        folder.mkdir(parents=True, exist_ok=True)
        config = folder / "mosquitto.conf"
        config.write_text(
            f"listener {self.port} 127.0.0.1\nallow_anonymous true\npersistence false\n"
        )
        binary = shutil.which("mosquitto") or "/usr/sbin/mosquitto"
        self.log = (folder / "mosquitto.log").open("wb")
        self.process = subprocess.Popen(
            [binary, "-c", str(config)], stdout=self.log, stderr=subprocess.STDOUT
        )
        wait_port(self.port, 10.0, self.process)

    def close(self) -> None:
        stop(self.process)
        self.log.close()


class Simulator:
    """``eva sim`` on a loopback endpoint; ``speed`` None: lockstep."""

    def __init__(
        self,
        folder: Path,
        world: str | None = None,
        speed: float | None = None,
        port: int | None = None,
    ) -> None:
        self.port = port or free_port()  # a port of its own: a backend restarted in place
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        folder.mkdir(parents=True, exist_ok=True)
        eva = shutil.which("eva") or str(Path(sys.executable).parent / "eva")
        command = [eva, "sim", "--listen", self.endpoint]
        command += ["--speed", "max" if speed is None else str(speed)]
        if world is not None:
            command += ["--world", world]
        self.log = (folder / "sim.log").open("wb")
        self.process = subprocess.Popen(command, stdout=self.log, stderr=subprocess.STDOUT)
        wait_port(self.port, 30.0, self.process)

    def close(self) -> None:
        stop(self.process)
        self.log.close()


class Isar:
    """ISAR 1.34, unpatched, started by its own ``isar-start`` with settings in the
    environment: no authentication, local storage, no database, MQTT without TLS."""

    def __init__(self, folder: Path, mqtt_port: int, connect: str, **extra: str) -> None:
        self.port = free_port()
        self.storage = folder / "storage"
        self.reports = folder / "eva-reports"
        folder.mkdir(parents=True, exist_ok=True)
        env = dict(os.environ)
        env.update(
            {
                "ISAR_ROBOT_PACKAGE": "eva_isar",
                "ISAR_API_PORT": str(self.port),
                "ISAR_AUTHENTICATION_ENABLED": "false",
                "ISAR_STORAGE_LOCAL_ENABLED": "true",
                "ISAR_STORAGE_BLOB_ENABLED": "false",
                "ISAR_LOCAL_STORAGE_PATH": str(self.storage),
                "ISAR_USE_DB": "false",
                "ISAR_MQTT_HOST": "127.0.0.1",
                "ISAR_MQTT_PORT": str(mqtt_port),
                "ISAR_MQTT_SSL_ENABLED": "false",
                "ISAR_OPEN_TELEMETRY_OTLP_EXPORTER_ENDPOINT": "",
                "ISAR_UPLOAD_INSPECTIONS_ASYNC": "false",
                "ISAR_RETURN_HOME_DELAY": "3600",
                "ISAR_ROBOT_API_STATUS_POLL_INTERVAL": "0.2",
                "ISAR_ISAR_ID": ISAR_ID,
                "ISAR_ROBOT_NAME": ROBOT_NAME,
                "EVA_ISAR_CONNECT": connect,
                "EVA_ISAR_REPORTS": str(self.reports),
            }
        )
        env.update(extra)
        self.log_path = folder / "isar.log"
        self.log = self.log_path.open("wb")
        self.started = time.monotonic()
        binary = shutil.which("isar-start") or str(Path(sys.executable).parent / "isar-start")
        self.process = subprocess.Popen(
            [binary], cwd=folder, env=env, stdout=self.log, stderr=subprocess.STDOUT
        )

    def wait_ready(self, timeout_s: float = 60.0) -> float:
        """Wait until the API answers; return the start-up time in wall seconds."""
        wait_port(self.port, timeout_s, self.process)
        return time.monotonic() - self.started

    def post(self, path: str, body: dict[str, Any] | None = None) -> tuple[int, Any]:
        data = json.dumps(body if body is not None else {}).encode()
        request = urllib.request.Request(
            f"http://127.0.0.1:{self.port}{path}",
            data=data,
            headers={"Content-Type": "application/json"},
            method="POST",
        )
        try:
            with urllib.request.urlopen(request, timeout=30) as answer:
                return answer.status, json.loads(answer.read() or b"null")
        except urllib.error.HTTPError as exc:
            return exc.code, exc.read().decode(errors="replace")

    def start_mission(self, body: dict[str, Any], settle_s: float = 10.0) -> tuple[int, Any]:
        """``POST /schedule/start-mission``; a 409 right after a mission (ISAR still moving
        between its own states) is asked again until ``settle_s`` has passed."""
        deadline = time.monotonic() + settle_s
        while True:
            status, answer = self.post("/schedule/start-mission", body)
            if status != 409 or time.monotonic() > deadline:
                return status, answer
            time.sleep(0.1)

    def close(self) -> None:
        stop(self.process, signal.SIGINT)
        self.log.close()

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace")[-4000:]


class MqttLog:
    """Every message under ``isar/#``: ``(wall time, topic, decoded JSON)``."""

    def __init__(self, port: int) -> None:
        import paho.mqtt.client as mqtt

        self.messages: list[tuple[float, str, Any]] = []
        self._lock = threading.Condition()
        self.client = mqtt.Client(
            mqtt.CallbackAPIVersion.VERSION2, protocol=mqtt.MQTTv5, client_id=f"eva-test-{port}"
        )
        self.client.on_message = self._on_message
        self.client.on_connect = lambda c, *_: c.subscribe("isar/#")
        self.client.connect("127.0.0.1", port)
        self.client.loop_start()

    def _on_message(self, _client, _userdata, message) -> None:
        try:
            payload = json.loads(message.payload or b"null")
        except ValueError:
            payload = None
        with self._lock:
            self.messages.append((time.monotonic(), message.topic, payload))
            self._lock.notify_all()

    def wait_for(
        self, predicate: Callable[[str, Any], bool], timeout_s: float, since: float = 0.0
    ) -> tuple[float, str, Any]:
        """The first message (received after ``since``) that ``predicate`` accepts."""
        deadline = time.monotonic() + timeout_s
        with self._lock:
            while True:
                for entry in self.messages:
                    if entry[0] >= since and predicate(entry[1], entry[2]):
                        return entry
                remaining = deadline - time.monotonic()
                if remaining <= 0:
                    raise TimeoutError(f"no matching MQTT message within {timeout_s:g} s")
                self._lock.wait(remaining)

    def of(self, topic: str) -> list[Any]:
        with self._lock:
            return [payload for _, t, payload in self.messages if t == topic]

    def close(self) -> None:
        self.client.loop_stop()
        self.client.disconnect()


def inspection_task(
    task_id: str,
    kind: str,
    pose: tuple[float, float, float],
    target: tuple[float, float] | None = None,
    tag: str = "tag",
    description: str = "eva test",
) -> dict[str, Any]:
    """One ISAR 1.34 inspection task in the ``asset`` frame."""
    import math

    x, y, yaw = pose
    tx, ty = target if target is not None else (x, y)
    return {
        "id": task_id,
        "type": "inspection",
        "tag": tag,
        "pose": {
            "position": {"x": x, "y": y, "z": 0.0, "frame_name": "asset"},
            "orientation": {
                "x": 0.0,
                "y": 0.0,
                "z": math.sin(yaw / 2),
                "w": math.cos(yaw / 2),
                "frame_name": "asset",
            },
            "frame_name": "asset",
        },
        "inspection": {
            "type": kind,
            "inspection_description": description,
            "inspection_target": {"x": tx, "y": ty, "z": 0.3, "frame_name": "asset"},
        },
    }


def return_home_task(task_id: str) -> dict[str, Any]:
    pose = inspection_task(task_id, "Image", (0.0, 0.0, 0.0))["pose"]
    return {"id": task_id, "type": "return_to_home", "pose": pose}


def mission_body(mission_id: str, tasks: list[dict[str, Any]]) -> dict[str, Any]:
    return {"mission_definition": {"id": mission_id, "name": mission_id, "tasks": tasks}}


def control_body(mission_id: str) -> dict[str, Any]:
    return {"mission_id": {"mission_id": mission_id}}


# -- the test world ---------------------------------------------------------------------------
# An 8 m x 6 m room (map frame = ISAR's robot frame = its asset frame: identity alignment)
# with a closed closet whose inside is free but cannot be reached, a red box that is not
# on the map, a gas leak (its cold plume shows in the IR image) and a dock.
START = (0.0, 0.0, 0.0)
DOCK = (-2.5, -2.0, 0.0)
BOX = (1.0, -1.5)
LEAK = (-2.5, 1.5)
CLOSET_INSIDE = (2.5, 1.5)  # free on the map, walled in: no path
IN_CLOSET_WALL = (1.5, 1.5)  # on the closet's west wall: not a free pose
WORLD = f"""version: 1
name: isar_test
map: map.yaml
robot: {{start: [{START[0]}, {START[1]}, {START[2]}]}}
dock: [{DOCK[0]}, {DOCK[1]}, {DOCK[2]}]
obstacles:
  - {{shape: box, center: [{BOX[0]}, {BOX[1]}], size: [0.4, 0.4], height: 0.4,
     color: [200, 30, 30]}}
gas_leaks:
  - {{center: [{LEAK[0]}, {LEAK[1]}], spread: 2.0, noise: 0.5}}
"""


def write_world(folder: Path) -> Path:
    """The test world (map.pgm, map.yaml, world.yaml) in ``folder``; returns world.yaml."""
    import cv2
    import numpy as np

    folder.mkdir(parents=True, exist_ok=True)
    img = np.full((120, 160), 254, np.uint8)  # 8 m x 6 m at 0.05 m, origin (-4, -3)
    img[[0, 1, -2, -1], :] = 0
    img[:, [0, 1, -2, -1]] = 0

    def cell(x: float, y: float) -> tuple[int, int]:  # map row 0 is the top (y = 3)
        return int((x + 4.0) / 0.05), int((3.0 - y) / 0.05)

    (c0, r0), (c1, r1) = cell(1.5, 2.5), cell(3.5, 0.5)
    img[r0 : r1 + 1, c0 : c0 + 2] = 0
    img[r0 : r1 + 1, c1 - 1 : c1 + 1] = 0
    img[r0 : r0 + 2, c0 : c1 + 1] = 0
    img[r1 - 1 : r1 + 1, c0 : c1 + 1] = 0
    cv2.imwrite(str(folder / "map.pgm"), img)
    (folder / "map.yaml").write_text(
        "image: map.pgm\nresolution: 0.05\norigin: [-4.0, -3.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    path = folder / "world.yaml"
    path.write_text(WORLD)
    return path


class SimProbe:
    """A Zenoh client of our own on the simulator's endpoint: the robot's state as the
    backend reports it (``srv/state``), independent of ISAR and of the adapter."""

    def __init__(self, endpoint: str, robot: str = "eva") -> None:
        from eva_missions.protocol import Keys
        from eva_missions.transport.rpc import RpcClient
        from eva_missions.transport.session import open_session

        self.session = open_session(connect=[endpoint])
        self.key = Keys(robot).service("state")
        self.rpc = RpcClient(self.session, 5.0)

    def state(self) -> dict[str, Any]:
        return self.rpc.call(self.key, {})

    def moving(self) -> bool:
        velocity = self.state().get("velocity") or {}
        return (
            abs(velocity.get("linear") or 0.0) > 1e-3 or abs(velocity.get("angular") or 0.0) > 1e-3
        )

    def wait(self, moving: bool, timeout_s: float, period_s: float = 0.02) -> float:
        """Wall seconds until the robot is (not) moving; TimeoutError past ``timeout_s``."""
        start = time.monotonic()
        while time.monotonic() - start < timeout_s:
            if self.moving() == moving:
                return time.monotonic() - start
            time.sleep(period_s)
        raise TimeoutError(f"the robot was not {'moving' if moving else 'still'} in {timeout_s} s")

    def position(self) -> tuple[float, float]:
        pose = self.state()["pose"]
        return float(pose["x"]), float(pose["y"])

    def close(self) -> None:
        self.session.close()


def wait_idle(log: MqttLog, since: float, timeout_s: float = 60.0) -> None:
    """ISAR says it awaits the next mission: its latest status since ``since`` is
    ``available`` (or ``home`` on the dock). The latest, not the first after some later
    moment: ISAR may publish its status before the mission's final status (two topics,
    no order between them)."""
    topic = f"isar/{ISAR_ID}/status"
    deadline = time.monotonic() + timeout_s
    while True:
        statuses = [e for e in list(log.messages) if e[0] >= since and e[1] == topic]
        if statuses and statuses[-1][2]["status"] in ("available", "home"):
            return
        if time.monotonic() > deadline:
            raise TimeoutError(f"ISAR did not become available within {timeout_s:g} s")
        time.sleep(0.05)


def run_mission(server: Isar, log: MqttLog, mission_id: str, tasks: list[dict]) -> dict:
    """Post a mission, wait for ISAR's final mission status; returns that message."""
    since = log.messages[-1][0] if log.messages else 0.0
    status, answer = server.start_mission(mission_body(mission_id, tasks))
    assert status == 200, (status, answer, server.log_text())
    _, _, final = log.wait_for(
        lambda topic, p: topic == f"isar/{ISAR_ID}/mission/{mission_id}" and p["status"] in FINAL,
        90.0,
        since,
    )
    wait_idle(log, since)  # ISAR's own state follows the mission's final status
    return final


def last_task_message(log: MqttLog, task_id: str) -> dict:
    return log.of(f"isar/{ISAR_ID}/task/{task_id}")[-1]


class Stack:
    """Broker, simulator (lockstep when ``speed`` is None) on the test world, the MQTT
    log and ISAR, started in that order; ``close()`` stops them in reverse."""

    def __init__(self, root: Path, speed: float | None = None) -> None:
        self.started = time.monotonic()
        world = write_world(root / "world")
        self.broker = Mosquitto(root / "mqtt")
        self.sim: Simulator | None = None
        self.log: MqttLog | None = None
        self.isar: Isar | None = None
        try:
            self.sim = Simulator(root / "sim", world=str(world), speed=speed)
            self.log = MqttLog(self.broker.port)
            self.isar = Isar(root / "isar", self.broker.port, self.sim.endpoint)
            self.isar.wait_ready(90.0)
            wait_idle(self.log, 0.0)
        except BaseException:
            self.close()
            raise
        self.ready_s = time.monotonic() - self.started

    def close(self) -> None:
        for part in (self.isar, self.log, self.sim, self.broker):
            if part is not None:
                part.close()
