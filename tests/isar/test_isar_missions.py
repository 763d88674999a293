"""ISAR, unpatched, runs inspection missions on Eva's lockstep simulator (real processes:
mosquitto, ``eva sim``, ``isar-start``). Statuses are read from what ISAR publishes on
MQTT; inspections from what its local storage holds."""

from __future__ import annotations

import ast
import json
import math
import time
from pathlib import Path

import pytest
from isar_harness import (
    BOX,
    CLOSET_INSIDE,
    IN_CLOSET_WALL,
    ISAR_ID,
    LEAK,
    Isar,
    Stack,
    inspection_task,
    isar_available,
    last_task_message,
    mission_body,
    return_home_task,
    run_mission,
)

# One worker runs every ISAR test: a real ISAR (its loop keeps most of a core busy)
# beside the mission-thread tests starved their simulator.
pytestmark = pytest.mark.xdist_group("isar")

WHY_NOT = isar_available()
if WHY_NOT is not None:  # the only skip: ISAR cannot be installed on this Python
    pytest.skip(WHY_NOT, allow_module_level=True)

import cv2  # noqa: E402
import numpy as np  # noqa: E402

IMAGE_POSE = (1.0, -0.5, -math.pi / 2)  # 1 m north of the box, facing it
THERMAL_POSE = (-1.5, 0.5, 3 * math.pi / 4)  # facing the leak
GAS_POSE = (-2.0, 1.0, 0.0)  # beside the leak


@pytest.fixture(scope="module")
def isar(tmp_path_factory):
    stack = Stack(tmp_path_factory.mktemp("isar"))
    try:
        yield stack.isar, stack.log
    finally:
        stack.close()


def stored(server: Isar, mission_id: str, kind: str) -> list[tuple[Path, dict]]:
    """``(data file, metadata)`` of every ``kind`` inspection ISAR stored for the mission."""
    folders = list(server.storage.glob(f"*__{mission_id}"))
    assert len(folders) == 1, list(server.storage.iterdir())
    found = []
    for meta in sorted(folders[0].glob(f"*__{kind}__*.json")):
        found.append((meta.with_suffix(".png"), json.loads(meta.read_text())["additional_meta"]))
    return found


def quaternion_yaw(text: str) -> float:
    x, y, z, w = (float(v) for v in ast.literal_eval(",".join(text.strip("[] ").split())))
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def red_centre(path: Path) -> bool:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert image is not None and image.shape == (240, 320, 3)
    b, g, r = image[90:150, 145:175].reshape(-1, 3).mean(axis=0)
    return r > 150 and g < 80 and b < 80


def plume_columns(path: Path) -> np.ndarray:
    """Image columns with the IR plume's saturated blue (the brief's HSV test)."""
    hsv = cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2HSV)
    mask = cv2.inRange(hsv, (100, 50, 50), (140, 255, 255))
    return np.nonzero(mask.any(axis=0))[0]


def test_four_tasks_image_thermal_co2_home_are_successful(isar) -> None:
    server, log = isar
    tasks = [
        inspection_task("img", "Image", IMAGE_POSE, BOX, tag="box", description="red box"),
        inspection_task("ir", "ThermalImage", THERMAL_POSE, LEAK, tag="leak", description="plume"),
        inspection_task("gas", "CO2Measurement", GAS_POSE, tag="leak", description="gas"),
        return_home_task("home"),
    ]
    final = run_mission(server, log, "m4", tasks)
    assert final["status"] == "successful", (final, server.log_text())
    for task_id in ("img", "ir", "gas"):
        assert last_task_message(log, task_id)["status"] == "successful"
    homes = [p for _, t, p in log.messages if "/task/" in t and p["task_type"] == "return_to_home"]
    assert homes and homes[-1]["status"] == "successful"

    ((image, meta),) = stored(server, "m4", "Image")
    assert red_centre(image)  # the photo shows the box, in the middle
    pose = meta["robot_pose"]["position"]
    assert math.dist((pose["x"], pose["y"]), IMAGE_POSE[:2]) < 0.15
    assert abs(quaternion_yaw(meta["robot_pose"]["orientation"]) - IMAGE_POSE[2]) < 0.15
    target = meta["target_position"]
    assert (target["x"], target["y"]) == BOX and meta["tag"] == "box"
    assert meta["inspection_description"] == "red box"

    ((thermal, tmeta),) = stored(server, "m4", "ThermalImage")
    columns = plume_columns(thermal)
    assert columns.size > 40 and columns[0] < 160 < columns[-1]  # the plume, centred
    tpose = tmeta["robot_pose"]["position"]
    assert math.dist((tpose["x"], tpose["y"]), THERMAL_POSE[:2]) < 0.15

    value = [p for _, t, p in log.messages if t == f"isar/{ISAR_ID}/inspection_value"][-1]
    assert value["inspection_type"] == "CO2Measurement" and value["unit"] == "%LEL"
    assert value["value"] > 0.0  # beside the leak, the detector reads gas

    report = json.loads((server.reports / "m4" / "report.json").read_text())
    assert report["status"] == "SUCCESS"
    assert math.dist(report["final_pose"][:2], (-2.5, -2.0)) < 0.2  # back on the dock

    poses = log.of(f"isar/{ISAR_ID}/pose")
    batteries = log.of(f"isar/{ISAR_ID}/battery")
    assert poses and {"x", "y", "z"} <= set(poses[-1]["pose"]["position"])
    assert batteries and 0.0 < batteries[-1]["battery_level"] <= 100.0


def test_return_home_on_the_dock_is_already_home(isar) -> None:
    # After the four-task mission the robot stands on its dock: ISAR's own return-home is
    # answered with RobotAlreadyHomeException, and ISAR goes home without a mission.
    server, log = isar
    since = time.monotonic()
    status, answer = server.post("/schedule/return-home")
    assert status == 200, (status, answer, server.log_text())
    log.wait_for(
        lambda topic, p: topic == f"isar/{ISAR_ID}/status" and p["status"] == "home", 20.0, since
    )
    reports = {p.name for p in server.reports.iterdir()}
    assert reports == {"m4"}  # no Eva mission ran for it


def test_unreachable_pose_fails_with_evas_reason_and_the_rest_is_done(isar) -> None:
    server, log = isar
    tasks = [
        inspection_task("shut", "Image", (*CLOSET_INSIDE, 0.0), (2.5, 2.0), tag="closet"),
        inspection_task("wall", "Image", (*IN_CLOSET_WALL, 0.0), BOX, tag="box"),
        inspection_task("gas2", "CO2Measurement", GAS_POSE, tag="leak"),
    ]
    final = run_mission(server, log, "mfail", tasks)
    assert final["status"] == "partially_successful", (
        final,
        [p for _, t, p in log.messages if "mfail" in t or "/task/" in t][-8:],
        server.log_text(),
    )
    failed = last_task_message(log, "shut")
    assert failed["status"] == "failed"
    assert failed["error_reason"] == "robot_infeasible_task_exception"
    assert failed["error_description"].startswith("unreachable")
    assert last_task_message(log, "wall")["status"] == "successful"
    assert last_task_message(log, "gas2")["status"] == "successful"
    # The pose in the wall is not free: photograph chose the view, and the metadata says so.
    ((image, meta),) = stored(server, "mfail", "Image")
    assert "view pose chosen by Eva" in meta["inspection_description"]
    assert red_centre(image)
    pose = meta["robot_pose"]["position"]
    assert abs(math.dist((pose["x"], pose["y"]), BOX) - 1.0) < 0.15


def test_tasks_outside_the_capabilities_are_rejected_by_isar(isar) -> None:
    server, _ = isar
    task = inspection_task("v", "Video", IMAGE_POSE, BOX)
    task["inspection"]["duration"] = 5.0
    status, _ = server.start_mission(mission_body("mvideo", [task]))
    assert status == 400


def test_isar_without_eva_isar_connect_stops_with_one_line(tmp_path: Path) -> None:
    import os
    import shutil
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith(("EVA_ISAR_", "ISAR_"))}
    env.update(
        ISAR_ROBOT_PACKAGE="eva_isar",
        ISAR_AUTHENTICATION_ENABLED="false",
        ISAR_MQTT_SSL_ENABLED="false",
        ISAR_API_PORT="0",
        ISAR_OPEN_TELEMETRY_OTLP_EXPORTER_ENDPOINT="",
    )
    binary = shutil.which("isar-start") or str(Path(sys.executable).parent / "isar-start")
    result = subprocess.run(
        [binary], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert result.returncode == 2
    last = (result.stdout + result.stderr).strip().splitlines()[-1]
    assert last.startswith("eva_isar: EVA_ISAR_CONNECT is not set"), last


def test_robot_is_offline_without_the_backends_liveliness(tmp_path: Path, monkeypatch) -> None:
    from isar_harness import Simulator, write_world
    from robot_interface.models.mission.status import RobotStatus

    sim = Simulator(tmp_path / "sim", world=str(write_world(tmp_path / "world")))
    monkeypatch.setenv("EVA_ISAR_CONNECT", sim.endpoint)
    monkeypatch.setenv("EVA_ISAR_REPORTS", str(tmp_path / "reports"))
    from eva_isar.robotinterface import Robot

    robot = Robot(robot_name="eva-sim", isar_id=ISAR_ID)  # the newest ISAR's signature
    try:
        deadline = time.monotonic() + 20.0
        while robot.robot_status() != RobotStatus.Available:
            assert time.monotonic() < deadline, robot.robot_status()
            time.sleep(0.1)
        assert 0.0 < robot.get_battery_level() <= 100.0
    finally:
        sim.close()
    deadline = time.monotonic() + 5.0  # zenoh's 1 s link lease, then the token is gone
    while robot.robot_status() != RobotStatus.Offline:
        assert time.monotonic() < deadline, robot.robot_status()
        time.sleep(0.1)
    try:
        # the backend restarted in place: the adapter connects to it afresh (the client
        # of the old one, reused, failed every later mission with backend_lost)
        old = robot._backend
        sim = Simulator(
            tmp_path / "sim2", world=str(write_world(tmp_path / "world")), port=sim.port
        )
        deadline = time.monotonic() + 20.0
        while robot.robot_status() != RobotStatus.Available:
            assert time.monotonic() < deadline, robot.robot_status()
            time.sleep(0.1)
        backend = robot._connected_backend()
        assert backend is not old and not backend.liveliness.lost
        assert backend.advance(0.1)["t"] > 0.0  # it answers
    finally:
        sim.close()
        robot.close()
