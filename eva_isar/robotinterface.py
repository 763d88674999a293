"""ISAR's ``robotinterface.Robot`` for Eva: ISAR loads it with ``ISAR_ROBOT_PACKAGE=eva_isar``.

Every method returns quickly and is safe from ISAR's threads: a mission runs on its
own thread (:class:`eva_isar.mission.MissionRun`), control only enqueues, and the
status queries read tables behind locks or ask the backend's ``srv/state`` with a
short timeout. Robot status: ``offline`` without the backend's liveliness, ``busy``
while a mission runs (paused included: the newest ISAR has no robot ``paused``),
``home`` standing on the dock, else ``available``.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from collections import Counter
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from queue import Queue
from threading import Thread
from typing import Any

from alitra import Frame, Orientation, Pose, Position
from robot_interface.models.exceptions.robot_exceptions import (
    ErrorMessage,
    ErrorReason,
    RobotAlreadyHomeException,
    RobotCommunicationException,
    RobotException,
    RobotInfeasibleMissionException,
    RobotMissionStatusException,
    RobotNoMissionRunningException,
    RobotRetrieveInspectionException,
    RobotTaskStatusException,
    RobotTelemetryNoUpdateException,
    RobotTelemetryPoseException,
)
from robot_interface.models.inspection.inspection import (
    CO2Measurement,
    GasMeasurementMetadata,
    Image,
    ImageMetadata,
    Inspection,
    ThermalImage,
    ThermalImageMetadata,
)
from robot_interface.models.mission.mission import Mission
from robot_interface.models.mission.status import MissionStatus, RobotStatus, TaskStatus
from robot_interface.models.mission.task import TASKS, InspectionTask, TaskTypes
from robot_interface.robot_interface import RobotInterface
from robot_interface.telemetry.mqtt_client import MqttTelemetryPublisher
from robot_interface.telemetry.payloads import TelemetryBatteryPayload, TelemetryPosePayload

from eva_isar import translate
from eva_isar.mission import CALL_TIMEOUT_S, FAILED, MissionRun
from eva_isar.settings import AdapterSettings, SettingsError, load_settings
from eva_missions import protocol
from eva_missions.backend import Backend
from eva_missions.geometry import quaternion_from_yaw
from eva_missions.language.compiler import compile_document
from eva_missions.language.errors import MissionError
from eva_missions.report.paths import safe_stem
from eva_missions.transport.errors import TransportError
from eva_missions.transport.liveliness import LivelinessWatch
from eva_missions.transport.rpc import RpcClient
from eva_missions.transport.session import open_session

CONNECT_TIMEOUT_S = 10.0
WARM_UP_TRIES = 30  # at start-up, wait this many times CONNECT_TIMEOUT_S for a backend
STATE_TIMEOUT_S = 1.0
STATE_MAX_AGE_S = 0.5  # wall: an idle robot's state is asked at most this often
HOME_RADIUS_M = 0.2  # on the dock: within this of the dock pose
TELEMETRY_PERIOD_S = 1.0
KEEP_RUNS = 20  # finished missions whose inspections can still be fetched
FALLBACK_NOTE = "view pose chosen by Eva: the given pose was not free or did not see the target"

_ERROR_REASON = {
    **dict.fromkeys(
        ("invalid_goal", "unreachable", "no_view", "no_line_of_sight", "no_dock", "unsupported"),
        ErrorReason.RobotInfeasibleTaskException,
    ),
    "backend_lost": ErrorReason.RobotCommunicationException,
}
_STATUS = {s.value: s for s in TaskStatus}
_MISSION_STATUS = {s.value: s for s in MissionStatus}
_KIND = {
    TaskTypes.TakeImage: translate.IMAGE,
    TaskTypes.TakeThermalImage: translate.THERMAL,
    TaskTypes.TakeCO2Measurement: translate.CO2,
    TaskTypes.ReturnToHome: translate.HOME,
}


def _settings() -> AdapterSettings:
    try:
        return load_settings()
    except SettingsError as exc:
        print(f"eva_isar: {exc}", file=sys.stderr)  # one line, then ISAR stops
        raise SystemExit(2) from None


def _driven(state: Mapping[str, Any]) -> bool:
    """Whether the robot is taken over or has a goal under way. Called when no mission of
    this adapter runs: that goal is another executive's (an ``eva run`` on the same
    backend), which a mission from ISAR would preempt."""
    return bool(state.get("teleop")) or bool(protocol.goals_under_way(state))


def _fresh_folder(folder: Path) -> Path:
    """``folder``, or ``folder-2``, ``-3``... if it holds a report already: ISAR may send
    a mission id again, and the earlier run's journal and photos must stay."""
    candidate, n = folder, 1
    while candidate.exists():
        n += 1
        candidate = folder.with_name(f"{folder.name}-{n}")
    return candidate


class Robot(RobotInterface):
    def __init__(self, robot_name: str | None = None, isar_id: str | None = None) -> None:
        self.settings = _settings()
        self.robot_name, self.isar_id = robot_name, isar_id
        self.keys = protocol.Keys(self.settings.robot)
        try:
            self.session = open_session(connect=[self.settings.connect])
        except Exception as exc:  # noqa: BLE001 - zenoh's ZError: one line
            print(f"eva_isar: cannot open a zenoh session ({exc})", file=sys.stderr)
            raise SystemExit(2) from None
        self.rpc = RpcClient(self.session, STATE_TIMEOUT_S)
        self._alive = LivelinessWatch(self.session, self.keys.alive)
        self._lock = threading.Lock()  # guards the fields below
        self._connect_lock = threading.Lock()  # one backend connection at a time
        self._closed = threading.Event()
        self._backend: Backend | None = None
        self._run: MissionRun | None = None
        self._runs: dict[str, MissionRun] = {}  # task id -> its mission (recent ones)
        self._task_objects: dict[str, TASKS] = {}  # task id -> ISAR's task object
        self._state: Mapping[str, Any] = {}
        self._state_at = -1e9
        self._info: Mapping[str, Any] = {}
        self._gas_unit = "unknown"
        self._gas_sub = self.session.declare_subscriber(self.keys.gas, self._on_gas)
        # Get ready for the first mission before ISAR serves its API (ISAR makes the robot
        # first): the skills and the compiler loaded, the backend connected (its world
        # info, the map, takes a while to fetch) and its planner warmed. Without a backend
        # yet, the connection is retried in the background.
        if not self._warm_up(tries=1):
            Thread(target=self._warm_up, name="eva-isar warm-up", daemon=True).start()

    # -- missions ------------------------------------------------------------------------------
    def initiate_mission(self, mission: Mission) -> None:
        with self._lock:
            if self._run is not None and self._run.running:
                raise RobotException(ErrorReason.RobotActionException, "a mission is running")
        repeated = sorted(i for i, n in Counter(t.id for t in mission.tasks).items() if n > 1)
        if repeated:  # task statuses are asked by id: two tasks of one id would be one
            raise RobotInfeasibleMissionException(f"task ids used twice: {', '.join(repeated)}")
        try:
            driven = _driven(self._robot_state())
        except RobotCommunicationException:
            driven = False  # connecting below says what is wrong
        if driven:
            raise RobotException(
                ErrorReason.RobotActionException,
                "another Eva mission or an operator is driving the robot",
            )
        only_home = [task.type for task in mission.tasks] == [TaskTypes.ReturnToHome]
        if only_home and self.robot_status() == RobotStatus.Home:
            raise RobotAlreadyHomeException("the robot is already on its dock")
        specs = [self._spec(task) for task in mission.tasks]
        try:
            document = translate.build_document(mission.id, specs)
            compiled = compile_document(document, f"isar:{mission.id}")
        except (translate.TranslationError, MissionError) as exc:
            raise RobotInfeasibleMissionException(" ".join(str(exc).split())[:500]) from None
        backend = self._connected_backend()
        report_dir = _fresh_folder(self.settings.reports / safe_stem(mission.id))
        run = MissionRun(mission.id, specs, compiled, backend, report_dir)
        with self._lock:
            self._run = run
            for spec, task in zip(specs, mission.tasks, strict=True):
                self._runs[spec.task_id] = run
                self._task_objects[spec.task_id] = task
            self._forget_old_runs()
        run.start()

    def task_status(self, task_id: str) -> TaskStatus:
        run = self._run_of(task_id, RobotTaskStatusException)
        status, reason, message = run.task_status(task_id)
        if status == FAILED:
            self._set_task_error(task_id, reason, message)
        return _STATUS[status]

    def mission_status(self, mission_id: str) -> MissionStatus:
        with self._lock:
            run = self._run
        if run is None or run.mission_id != mission_id:
            raise RobotMissionStatusException(f"no mission {mission_id} on this robot")
        return _MISSION_STATUS[run.mission_status()]

    def stop(self) -> None:
        run = self._current()
        if run is None:
            return  # nothing runs: the robot stands still already
        run.stop()

    def pause(self) -> None:
        run = self._current()
        if run is None:
            raise RobotNoMissionRunningException("no mission is running")
        if not run.pause():
            raise RobotException(ErrorReason.RobotActionException, "Eva did not pause")

    def resume(self) -> None:
        run = self._current()
        if run is None:
            raise RobotNoMissionRunningException("no mission is running")
        if not run.resume():
            raise RobotException(ErrorReason.RobotActionException, "Eva did not resume")

    # -- inspections -----------------------------------------------------------------------------
    def get_inspection(self, task: InspectionTask) -> Inspection:
        run = self._run_of(task.id, RobotRetrieveInspectionException)
        state = run.task_state(task.id)
        record = state.record or {}
        if state.status != "successful" or not record:
            raise RobotRetrieveInspectionException(f"task {task.id} has no inspection")
        inspection_id = getattr(task, "inspection_id", None) or task.id
        description = task.inspection_description or ""
        if state.fallback:
            description = f"{description} ({FALLBACK_NOTE})".strip()
        frame = task.robot_pose.position.frame
        target = getattr(task, "target", None) or task.robot_pose.position
        common = {
            "start_time": state.started or datetime.now(timezone.utc),
            "target_position": target,
            "tag_id": task.tag_id,
            "inspection_description": description,
        }
        if task.type == TaskTypes.TakeCO2Measurement:
            pose = self._pose_out(state.spec.pose, frame, task.robot_pose.position.z)
            metadata = GasMeasurementMetadata(robot_pose=pose, file_type="", **common)
            return CO2Measurement(
                id=inspection_id,
                metadata=metadata,
                value=float(record["mean"]),
                unit=self._gas_unit,
            )
        pose = self._pose_out(record.get("pose"), frame, task.robot_pose.position.z)
        try:
            data = (run.report_dir / str(record["photo"])).read_bytes()
        except (OSError, KeyError) as exc:
            raise RobotRetrieveInspectionException(f"photo of task {task.id}: {exc}") from None
        if task.type == TaskTypes.TakeThermalImage:
            meta = ThermalImageMetadata(robot_pose=pose, file_type="png", **common)
            return ThermalImage(id=inspection_id, metadata=meta, data=data)
        meta = ImageMetadata(robot_pose=pose, file_type="png", **common)
        return Image(id=inspection_id, metadata=meta, data=data)

    def register_inspection_callback(self, callback_function) -> None:
        self._inspection_callback = callback_function  # inspections are fetched, not pushed

    def generate_media_config(self) -> None:
        return None

    # -- robot state -------------------------------------------------------------------------------
    def robot_status(self) -> RobotStatus:
        with self._lock:
            if not self._alive.poll():
                return RobotStatus.Offline
            if self._run is not None and self._run.running:
                return RobotStatus.Busy
        try:
            state = self._robot_state()
        except RobotCommunicationException:
            return RobotStatus.Offline
        if _driven(state):  # another Eva mission, or an operator, has the robot
            return RobotStatus.Busy
        dock = self._info.get("dock")
        pose = state.get("pose") or {}
        if dock and "x" in pose:
            if math.hypot(pose["x"] - dock[0], pose["y"] - dock[1]) <= HOME_RADIUS_M:
                return RobotStatus.Home
        return RobotStatus.Available

    def get_battery_level(self) -> float:
        battery = self._robot_state().get("battery")
        if battery is None:
            raise RobotCommunicationException("the robot reports no battery")
        return round(100.0 * float(battery), 1)

    def get_telemetry_publishers(self, queue: Queue, isar_id: str, robot_name: str) -> list[Thread]:
        publishers = [
            (self._pose_telemetry, f"isar/{isar_id}/pose", "pose"),
            (self._battery_telemetry, f"isar/{isar_id}/battery", "battery"),
        ]
        threads = []
        for method, topic, name in publishers:
            publisher = MqttTelemetryPublisher(queue, method, topic, TELEMETRY_PERIOD_S)
            threads.append(
                Thread(
                    target=publisher.run,
                    args=(isar_id, robot_name),
                    name=f"eva-isar {name} telemetry",
                    daemon=True,
                )
            )
        return threads

    def _pose_telemetry(self, isar_id: str, robot_name: str) -> str:
        try:
            pose = (self._robot_state().get("pose")) or {}
        except RobotCommunicationException as exc:
            raise RobotTelemetryPoseException(exc.error_description) from None
        if "x" not in pose:
            raise RobotTelemetryPoseException("no pose estimate yet")
        out = self._pose_out([pose["x"], pose["y"], pose.get("yaw", 0.0)], Frame("asset"), 0.0)
        payload = TelemetryPosePayload(
            pose=out, isar_id=isar_id, robot_name=robot_name, timestamp=datetime.now(timezone.utc)
        )
        return payload.model_dump_json()

    def _battery_telemetry(self, isar_id: str, robot_name: str) -> str:
        try:
            level = self.get_battery_level()
        except RobotCommunicationException as exc:  # skipped: the publisher tries again
            raise RobotTelemetryNoUpdateException(exc.error_description) from None
        payload = TelemetryBatteryPayload(
            battery_level=level,
            isar_id=isar_id,
            robot_name=robot_name,
            timestamp=datetime.now(timezone.utc),
        )
        return payload.model_dump_json()

    # -- helpers ---------------------------------------------------------------------------------
    def _spec(self, task: TASKS) -> translate.TaskSpec:
        kind = _KIND.get(task.type)
        if kind is None:
            raise RobotInfeasibleMissionException(f"task {task.id}: '{task.type}' is not supported")
        pose = getattr(task, "robot_pose", None)
        if pose is None and task.type != TaskTypes.ReturnToHome:
            raise RobotInfeasibleMissionException(f"task {task.id}: no robot pose")
        target = getattr(task, "target", None)
        align = self.settings.alignment
        xyyaw = None
        if pose is not None and kind != translate.HOME:
            frame = pose.position.frame.name
            x, y = align.to_map(pose.position.x, pose.position.y, frame)
            try:
                yaw = float(pose.orientation.to_euler_array()[0])  # ZYX: yaw first
            except ValueError as exc:  # a zero-norm quaternion, say: no heading at all
                raise RobotInfeasibleMissionException(
                    f"task {task.id}: bad orientation ({' '.join(str(exc).split())[:200]})"
                ) from None
            xyyaw = (x, y, align.yaw_to_map(yaw, pose.orientation.frame.name))
        xy = None
        if target is not None:
            xy = align.to_map(target.x, target.y, target.frame.name)
        return translate.TaskSpec(task.id, kind, xyyaw, xy)

    def _pose_out(self, pose: Any, frame: Frame, z: float) -> Pose:
        """Eva's map pose ``[x, y, yaw]`` as an ISAR pose in ``frame`` (robot or asset)."""
        x, y, yaw = (float(v) for v in (pose or [0.0, 0.0, 0.0])[:3])
        if frame.name != "robot":
            x, y = self.settings.alignment.to_asset(x, y)
            yaw = self.settings.alignment.yaw_to_asset(yaw)
        quat = Orientation(*quaternion_from_yaw(yaw), frame=frame)
        return Pose(position=Position(x, y, z, frame=frame), orientation=quat, frame=frame)

    def _connected_backend(self) -> Backend:
        """The backend, connected once and again after it was lost (one at a time)."""
        with self._connect_lock:
            return self._connect()

    def _connect(self) -> Backend:
        with self._lock:
            backend, alive = self._backend, self._alive.poll()
        # A backend that went away and came back (restarted) is a new backend: its clock,
        # world and goals start afresh, and a client of the old one fails every mission.
        if backend is not None and alive:
            backend.liveliness.poll()  # (its own watch: did its token go away meanwhile?)
            if not backend.liveliness.lost:
                return backend
        if backend is not None:
            with self._lock:
                self._backend = None
            backend.close()
        if self._closed.is_set():
            raise RobotCommunicationException("the adapter is closed")
        backend = Backend(self.session, self.settings.robot, call_timeout_s=CALL_TIMEOUT_S)
        try:
            backend.connect(CONNECT_TIMEOUT_S)
        except TransportError as exc:
            backend.close()
            raise RobotCommunicationException(f"no Eva backend: {exc}") from None
        with self._lock:
            self._backend = backend
            self._info = backend.info
        return backend

    def _warm_up(self, tries: int = WARM_UP_TRIES) -> bool:
        """Load what the first mission needs before it comes: the skills and the
        compiler (a sample mission compiled and thrown away), then the backend and its
        planner. False when no backend answered in ``tries`` attempts."""
        sample = [
            translate.TaskSpec("warm", kind, (0.0, 0.0, 0.0), (1.0, 0.0))
            for kind in translate.TASK_TYPES
        ]
        compile_document(translate.build_document("warm-up", sample), "isar:warm-up")
        for attempt in range(tries):
            if self._closed.is_set():
                return False
            try:
                backend = self._connected_backend()
            except RobotCommunicationException:
                if attempt + 1 < tries:
                    self._closed.wait(1.0)  # initiate_mission tries again anyway
                continue
            self._warm_planner(backend)
            return True
        return False

    def _warm_planner(self, backend: Backend) -> None:
        """One read-only ``view_poses`` query: the backend's first path plan (its costmap
        and planner set up) happens now, not in the first mission's first goal. It moves
        nothing; a backend without the service is simply not warmed."""
        x, y, _ = backend.pose
        try:
            backend.call(
                "view_poses", {"target": [x + 1.0, y], "radius": 1.0, "candidates": 1}, 30.0
            )
        except TransportError:
            pass

    def close(self) -> None:
        """Stop the mission (if any) and close the Zenoh session (ISAR never calls this;
        tests and embedders do)."""
        self._closed.set()
        run = self._current()
        if run is not None:
            run.stop()
        with self._connect_lock:
            with self._lock:
                backend, self._backend = self._backend, None
            if backend is not None:
                backend.close()
            self._gas_sub.undeclare()
            self._alive.close()
            self.session.close()

    def _robot_state(self) -> Mapping[str, Any]:
        """The latest state: the mission's own snapshot while one runs, else ``srv/state``
        (asked at most every STATE_MAX_AGE_S)."""
        with self._lock:
            run, backend = self._run, self._backend
            if run is not None and run.running and backend is not None and backend.snapshot:
                return backend.snapshot
            if time.monotonic() - self._state_at < STATE_MAX_AGE_S:
                return self._state
        try:
            if not self._info:
                info = self.rpc.call(self.keys.service("world_info"), {}, CONNECT_TIMEOUT_S)
                with self._lock:
                    self._info = info
            state = self.rpc.call(self.keys.service("state"), {}, STATE_TIMEOUT_S)
        except TransportError as exc:
            raise RobotCommunicationException(f"Eva backend: {exc}") from None
        with self._lock:
            self._state, self._state_at = state, time.monotonic()
        return state

    def _on_gas(self, sample: Any) -> None:
        # callbacks only record: the unit the detector states for its level
        try:
            self._gas_unit = str(
                protocol.decode(sample.payload.to_bytes()).get("unit") or "unknown"
            )
        except Exception:  # noqa: BLE001 - a bad message must not kill zenoh's thread
            return

    def _current(self) -> MissionRun | None:
        with self._lock:
            run = self._run
        return run if run is not None and run.running else None

    def _run_of(self, task_id: str, error: type[RobotException]) -> MissionRun:
        with self._lock:
            run = self._runs.get(task_id)
        if run is None:
            raise error(f"no task {task_id} on this robot")
        return run

    def _set_task_error(self, task_id: str, reason: str | None, message: str) -> None:
        """A failed task carries Eva's reason: ISAR publishes the error message of its own
        task object (the one ``initiate_mission`` received), so it is set there."""
        with self._lock:
            task = self._task_objects.get(task_id)
        if task is None or task.error_message is not None:
            return
        text = f"{reason}: {message}" if message else str(reason)
        task.error_message = ErrorMessage(
            error_reason=_ERROR_REASON.get(str(reason), ErrorReason.RobotActionException),
            error_description=text,
        )

    def _forget_old_runs(self) -> None:
        runs = list(dict.fromkeys(self._runs.values()))
        for old in runs[:-KEEP_RUNS]:
            for task_id in [t for t, r in self._runs.items() if r is old]:
                del self._runs[task_id]
                self._task_objects.pop(task_id, None)
