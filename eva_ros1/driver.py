"""The ROS 1 robot as a driver of the backend SDK (:class:`Ros1Driver`).

Callbacks of rospy's threads only store the latest message (or queue scans) behind one
lock; the server's loop thread reads them through the :class:`~eva_backend.driver.Driver`
methods. Navigation goes to move_base over actionlib; rotate, circle, recovery, teleop
run in the SDK closed loop on ``/cmd_vel``. A sensor whose topic never delivered a
message is not in :attr:`capabilities`, and asking for it raises
:class:`~eva_backend.driver.Unsupported` naming the topic: nothing ever waits for it.

Import only after :func:`eva_ros1.rosenv.ensure_ros`.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from typing import Any

import actionlib
import rospy
import tf2_ros
from actionlib_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from move_base_msgs.msg import MoveBaseAction, MoveBaseGoal
from nav_msgs.msg import OccupancyGrid, Odometry
from sensor_msgs.msg import BatteryState as RosBattery
from sensor_msgs.msg import CompressedImage, Image, LaserScan
from std_msgs.msg import Float32

from eva_backend.driver import Driver, MotionGoal, Rejection, Unsupported
from eva_backend.messages import (
    ABORTED,
    CANCELED,
    EXECUTING,
    SUCCEEDED,
    BatteryState,
    Frame,
    GasReading,
    Pose,
    Progress,
    Reason,
    RobotInfo,
    Scan,
)
from eva_backend.messages import Twist as EvaTwist
from eva_missions.geometry import quaternion_from_yaw
from eva_missions.gridmap import FREE, GridMap
from eva_ros1 import convert
from eva_ros1.config import BridgeConfig
from sim_backend.camera import encode_png

# How long (ROS time) a scan waits for tf at its stamp before it is dropped.
SCAN_TF_WAIT_S = 0.5
DEFAULT_COV = (1e-4, 0.0, 0.0, 0.0, 1e-4, 0.0, 0.0, 0.0, 1e-4)
_TERMINAL_NAMES = {
    GoalStatus.PREEMPTED: "PREEMPTED",
    GoalStatus.ABORTED: "ABORTED",
    GoalStatus.REJECTED: "REJECTED",
    GoalStatus.RECALLED: "RECALLED",
    GoalStatus.LOST: "LOST",
}


class StartupError(RuntimeError):
    """The robot is not there (no map in time): one line for the user."""


class _MoveBaseGoal(MotionGoal):
    """One move_base goal, polled through its actionlib client goal handle."""

    def __init__(self, driver: Ros1Driver, handle: Any) -> None:
        self._driver = driver
        self._handle = handle
        self._cancelled = False

    def poll(self) -> Progress:
        handle = self._handle
        if handle.get_comm_state() != actionlib.CommState.DONE:
            return Progress(EXECUTING, {"phase": "move_base"})
        status = handle.get_goal_status()
        if status == GoalStatus.SUCCEEDED:
            return Progress(SUCCEEDED, {}, {"pose": list(self._driver.pose().xyyaw)})
        text = handle.get_goal_status_text() or ""
        name = _TERMINAL_NAMES.get(status, str(status))
        if status == GoalStatus.ABORTED:
            reason = Reason.UNREACHABLE
        elif status in (GoalStatus.PREEMPTED, GoalStatus.RECALLED):
            reason = Reason.PREEMPTED  # someone else's goal replaced ours
        else:
            reason = Reason.DRIVER_ERROR
        message = f"move_base: {name}" + (f" ({text})" if text else "")
        return Progress(ABORTED, {}, {"reason": reason, "message": message[:200]})

    def cancel(self) -> None:
        if not self._cancelled:
            self._cancelled = True
            self._handle.cancel()  # move_base ends it PREEMPTED


class _DockGoal(MotionGoal):
    """Charge on the dock: the robot stands on it; the goal succeeds when
    ``/battery_state`` reaches ``until`` (the dock's contacts do the charging)."""

    def __init__(self, driver: Ros1Driver, until: float) -> None:
        self._driver = driver
        self._until = until
        self._cancelled = False

    def poll(self) -> Progress:
        if self._cancelled:
            return Progress(CANCELED, {}, {"reason": Reason.CANCELED})
        battery = self._driver.battery()
        if battery is None:
            return Progress(EXECUTING, {})
        if battery.level >= self._until - 1e-6:
            return Progress(SUCCEEDED, {"battery": battery.level}, {"battery": battery.level})
        return Progress(
            EXECUTING, {"battery": round(battery.level, 4), "charging": battery.charging}
        )

    def cancel(self) -> None:
        self._cancelled = True


class Ros1Driver(Driver):
    deadman_policy = "stop"

    def __init__(self, config: BridgeConfig) -> None:
        self.config = config
        self._lock = threading.Lock()
        self._map_msg: Any = None
        self._grid: GridMap | None = None
        self._amcl: Any = None
        self._odom: Any = None
        self._scans: deque[Any] = deque(maxlen=config.scan_max)
        self._scans_seen = False
        self._frames: dict[str, Any] = {}
        self._gas: Any = None  # (ros time, level)
        self._battery: Any = None
        self._last_pose = Pose(0.0, 0.0, 0.0, 0.0, DEFAULT_COV)
        self._tf = tf2_ros.Buffer(cache_time=rospy.Duration(30.0))
        self._tf_listener = tf2_ros.TransformListener(self._tf)
        self._cmd_vel = rospy.Publisher(config.cmd_vel_topic, Twist, queue_size=1)
        self._move_base = actionlib.ActionClient(config.move_base_action, MoveBaseAction)
        self._move_base_up = False
        self.master_lost = False  # set by the bridge: unregistering would call the master
        self._dock: tuple[float, float, float] | None = config.dock
        self._subscribers = self._subscribe()

    # -- set-up ---------------------------------------------------------------------------
    def _subscribe(self) -> list[Any]:
        c = self.config
        subs = [
            rospy.Subscriber(c.map_topic, OccupancyGrid, self._on_map, queue_size=1),
            rospy.Subscriber(
                c.amcl_pose_topic, PoseWithCovarianceStamped, self._store("_amcl"), queue_size=1
            ),
            rospy.Subscriber(c.odom_topic, Odometry, self._store("_odom"), queue_size=1),
            rospy.Subscriber(c.scan_topic, LaserScan, self._on_scan, queue_size=10),
        ]
        for kind, topic, kind_type in (
            ("rgb", c.camera_topic, c.camera_type),
            ("ir", c.ir_topic, c.ir_type),
        ):
            if topic:
                msg_type = CompressedImage if kind_type == "compressed" else Image
                subs.append(
                    rospy.Subscriber(
                        topic, msg_type, self._on_frame(kind), queue_size=1, buff_size=2**24
                    )
                )
        if c.gas_topic:
            subs.append(rospy.Subscriber(c.gas_topic, Float32, self._on_gas, queue_size=5))
        if c.battery_topic:
            subs.append(
                rospy.Subscriber(c.battery_topic, RosBattery, self._store("_battery"), queue_size=1)
            )
        return subs

    def wait_ready(self) -> None:
        """Block (bounded by the config's timeouts) until the map is in; look for move_base."""
        c = self.config
        wall = threading.Event()
        for _ in range(int(c.map_timeout_s / 0.05)):
            with self._lock:
                if self._grid is not None:
                    break
            wall.wait(0.05)
        else:
            raise StartupError(
                f"no map on {c.map_topic} within {c.map_timeout_s:g} s (is map_server running?)"
            )
        self._move_base_up = self._move_base.wait_for_server(rospy.Duration(c.action_timeout_s))
        self._dock = c.dock if c.dock is not None else self._dock_from_param()
        self._wait_sensors(c.discovery_timeout_s)

    def _wait_sensors(self, timeout_s: float) -> None:
        """Give every configured sensor topic up to ``timeout_s`` (wall) to deliver, so
        that the capabilities of the first ``world_info`` are the robot's, not a race."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self._silent_topics():
            time.sleep(0.05)

    def _silent_topics(self) -> list[str]:
        """The configured sensor topics that never delivered a message."""
        c = self.config
        with self._lock:
            seen = {
                c.scan_topic: bool(self._scans) or self._scans_seen,
                c.odom_topic: self._odom is not None,
                c.amcl_pose_topic: self._amcl is not None,
                c.camera_topic: "rgb" in self._frames,
                c.ir_topic: "ir" in self._frames,
                c.gas_topic: self._gas is not None,
                c.battery_topic: self._battery is not None,
            }
        return [topic for topic, ok in seen.items() if topic and not ok]

    def _dock_from_param(self) -> tuple[float, float, float] | None:
        """The dock pose from the ROS parameter ``dock_param``, when it is a valid pose."""
        name = self.config.dock_param
        if not name:
            return None
        try:
            value = rospy.get_param(name, None)
        except (OSError, KeyError):  # pragma: no cover - the master answered a moment ago
            return None
        if not isinstance(value, list) or len(value) not in (2, 3):
            return None
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in value):
            return None
        return (float(value[0]), float(value[1]), float(value[2]) if len(value) == 3 else 0.0)

    # -- callbacks (rospy threads: store only) ----------------------------------------------
    def _store(self, attr: str) -> Any:
        def callback(msg: Any) -> None:
            with self._lock:
                setattr(self, attr, msg)

        return callback

    def _on_map(self, msg: Any) -> None:
        grid = convert.grid_of(msg)  # conversion outside the lock: maps are big
        with self._lock:
            self._map_msg, self._grid = msg, grid

    def _on_scan(self, msg: Any) -> None:
        with self._lock:
            self._scans.append(msg)
            self._scans_seen = True

    def _on_frame(self, kind: str) -> Any:
        def callback(msg: Any) -> None:
            with self._lock:
                self._frames[kind] = msg

        return callback

    def _on_gas(self, msg: Any) -> None:
        with self._lock:
            self._gas = (rospy.get_time(), float(msg.data))

    # -- capabilities ---------------------------------------------------------------------
    # A property where Driver has an attribute (mypy: override): what this robot has
    # changes while it runs, as its topics appear.
    @property
    def capabilities(self) -> frozenset[str]:  # type: ignore[override]
        """What the robot has now: navigate when move_base answered, sensors once their
        topic delivered."""
        caps = {"velocity"}
        if self._move_base_up or self._move_base.wait_for_server(rospy.Duration(0.001)):
            self._move_base_up = True
            caps.add("navigate")
        with self._lock:
            if self._scans_seen:
                caps.add("scan")
            if "rgb" in self._frames:
                caps.add("camera/rgb")
            if "ir" in self._frames:
                caps.add("camera/ir")
            if self._gas is not None:
                caps.add("gas")
            if self._battery is not None:
                caps.add("battery")
                if self._dock is not None:
                    caps.add("dock")
        return frozenset(caps)

    # -- time and state -------------------------------------------------------------------
    def now(self) -> float:
        return rospy.get_time()

    def _lookup(self, stamp: Any) -> Any | None:
        c = self.config
        try:
            return self._tf.lookup_transform(c.map_frame, c.base_frame, stamp)
        except (
            tf2_ros.LookupException,
            tf2_ros.ConnectivityException,
            tf2_ros.ExtrapolationException,
        ):
            return None

    def _cov(self) -> tuple[float, ...]:
        with self._lock:
            amcl = self._amcl
        return convert.covariance3(amcl.pose.covariance) if amcl is not None else DEFAULT_COV

    def pose(self) -> Pose:
        """tf ``map -> base_footprint`` (latest), with amcl's covariance; the last known
        pose while tf has none."""
        tf = self._lookup(rospy.Time(0))
        if tf is not None:
            t, r = tf.transform.translation, tf.transform.rotation
            self._last_pose = Pose(
                tf.header.stamp.to_sec(), t.x, t.y, convert.yaw_of(r), self._cov()
            )
        return self._last_pose

    def velocity(self) -> EvaTwist:
        with self._lock:
            odom = self._odom
        if odom is None:
            return EvaTwist()
        return EvaTwist(odom.twist.twist.linear.x, odom.twist.twist.angular.z)

    def odometry(self) -> dict[str, Any]:
        """The latest /odom in the shape of the simulator's (``odom`` publication)."""
        with self._lock:
            odom = self._odom
        if odom is None:
            return {}
        p = odom.pose.pose
        return {
            "header": {"stamp": odom.header.stamp.to_sec(), "frame_id": odom.header.frame_id},
            "child_frame_id": odom.child_frame_id,
            "pose": {"x": p.position.x, "y": p.position.y, "yaw": convert.yaw_of(p.orientation)},
            "twist": {"v": odom.twist.twist.linear.x, "w": odom.twist.twist.angular.z},
        }

    def grid_map(self) -> GridMap:
        with self._lock:
            grid = self._grid
        if grid is None:
            raise Unsupported(f"{self.config.map_topic}: no map received")
        return grid

    def info(self) -> RobotInfo:
        return RobotInfo(world=self.config.world, start=None, dock=self._dock)

    def battery(self) -> BatteryState | None:
        with self._lock:
            msg = self._battery
        if msg is None:
            return None
        level = float(msg.percentage)
        if not math.isfinite(level):
            return None
        charging = msg.power_supply_status == RosBattery.POWER_SUPPLY_STATUS_CHARGING
        return BatteryState(
            msg.header.stamp.to_sec() or self.now(), min(max(level, 0.0), 1.0), charging
        )

    def gas(self) -> GasReading | None:
        with self._lock:
            gas = self._gas
        if gas is None:
            return None
        pose = self.pose()
        return GasReading(gas[0], gas[1], pose.x, pose.y, self.config.gas_unit)

    def take_scans(self) -> list[Scan]:
        with self._lock:
            msgs = list(self._scans)
            self._scans.clear()
            odom = self._odom
        spin = abs(odom.twist.twist.angular.z) if odom is not None else 0.0
        std = Pose(0, 0, 0, 0, self._cov()).std
        placed, waiting = convert.pair_scans_with_poses(
            msgs, self._lookup, rospy.get_time(), SCAN_TF_WAIT_S
        )
        scans = []
        for msg, tf in placed:
            t, r = tf.transform.translation, tf.transform.rotation
            scans.append(
                Scan(
                    t=msg.header.stamp.to_sec(),
                    angle_min=float(msg.angle_min),
                    angle_increment=float(msg.angle_increment),
                    range_min=float(msg.range_min),
                    range_max=float(msg.range_max),
                    ranges=convert.scan_ranges(msg),
                    pose=(t.x, t.y, convert.yaw_of(r)),
                    pose_std=std,
                    angular_speed=spin,
                )
            )
        if waiting:
            with self._lock:  # before those that came meanwhile; the oldest go first
                newer = list(self._scans)
                self._scans.clear()
                self._scans.extend(waiting + newer)
        return scans

    def camera(self, kind: str) -> Frame:
        c = self.config
        topic = {"rgb": c.camera_topic, "ir": c.ir_topic}.get(kind)
        if not topic:
            raise Unsupported(f"camera/{kind}: no topic configured for this camera")
        with self._lock:
            msg = self._frames.get(kind)
        if msg is None:
            raise Unsupported(f"camera/{kind}: no image ever arrived on {topic}")
        compressed = (c.camera_type if kind == "rgb" else c.ir_type) == "compressed"
        try:
            rgb = convert.rgb_of_compressed(msg) if compressed else convert.rgb_of_image(msg)
        except ValueError as exc:
            raise Unsupported(f"camera/{kind} on {topic}: {exc}") from None
        tf = self._lookup(msg.header.stamp)
        pose = (
            self.pose().xyyaw
            if tf is None
            else (
                tf.transform.translation.x,
                tf.transform.translation.y,
                convert.yaw_of(tf.transform.rotation),
            )
        )
        hfov = c.camera_hfov_deg if kind == "rgb" else c.ir_hfov_deg
        return Frame(
            msg.header.stamp.to_sec() or self.now(),
            encode_png(rgb),
            int(rgb.shape[1]),
            int(rgb.shape[0]),
            hfov,
            tuple(pose),
        )

    # -- commands -------------------------------------------------------------------------
    def start_goal(self, action: str, goal: dict[str, Any]) -> MotionGoal | str:
        if action == "dock":
            return self._start_dock(goal)
        if action != "navigate":
            return Reason.UNSUPPORTED
        target = _target(goal)
        if target is None:
            return Reason.INVALID_GOAL
        problem = self.goal_problem(target[0], target[1])
        if problem is not None:
            return Rejection(Reason.INVALID_GOAL, problem)
        if not self._move_base_up:
            return Rejection(
                Reason.UNSUPPORTED, f"{self.config.move_base_action}: action server not found"
            )
        msg = MoveBaseGoal()
        msg.target_pose.header.frame_id = self.config.map_frame
        msg.target_pose.header.stamp = rospy.Time.now()
        msg.target_pose.pose.position.x, msg.target_pose.pose.position.y = target[0], target[1]
        yaw = target[2] if target[2] is not None else self.pose().yaw
        q = quaternion_from_yaw(yaw)
        o = msg.target_pose.pose.orientation
        o.x, o.y, o.z, o.w = q
        self.halt_velocity()
        return _MoveBaseGoal(self, self._move_base.send_goal(msg))

    def _start_dock(self, goal: dict[str, Any]) -> MotionGoal | str:
        if self._dock is None:
            return Rejection(Reason.NO_DOCK, "no dock pose (config 'dock' or 'dock_param')")
        if self.battery() is None:
            topic = self.config.battery_topic or "battery_topic"
            return Rejection(Reason.UNSUPPORTED, f"{topic}: no battery state ever arrived")
        until = goal.get("until", 1.0)
        if not isinstance(until, (int, float)) or isinstance(until, bool) or not 0 < until <= 1:
            return Reason.INVALID_GOAL
        x, y, _ = self.pose().xyyaw
        away = math.hypot(x - self._dock[0], y - self._dock[1])
        if away > self.config.dock_radius_m:
            return Rejection(Reason.NOT_AT_DOCK, f"{away:.2f} m from the dock")
        self.halt_velocity()
        return _DockGoal(self, float(until))

    def goal_problem(self, x: float, y: float) -> str | None:
        """Why a navigation goal at (x, y) cannot be sent: off the map, occupied, unknown."""
        grid = self.grid_map()
        ix, iy = grid.world_to_cell(x, y)
        if not grid.in_bounds(ix, iy):
            return f"goal ({x:.2f}, {y:.2f}) is off {self.config.map_topic}"
        value = int(grid.grid[iy, ix])
        if value != FREE:
            what = "an occupied" if value > 0 else "an unknown"
            return f"goal ({x:.2f}, {y:.2f}) is in {what} cell of {self.config.map_topic}"
        return None

    def set_velocity(self, linear: float, angular: float) -> None:
        msg = Twist()
        msg.linear.x, msg.angular.z = float(linear), float(angular)
        self._cmd_vel.publish(msg)

    def halt_velocity(self) -> None:
        self._cmd_vel.publish(Twist())

    def stop(self) -> None:
        # The server cancels the running goal's handle itself; this halts the base.
        self.halt_velocity()

    def close(self) -> None:
        self.halt_velocity()
        if self.master_lost:
            return
        for sub in self._subscribers:
            sub.unregister()
        self._cmd_vel.unregister()


def _target(goal: dict[str, Any]) -> tuple[float, float, float | None] | None:
    pose = goal.get("pose")
    if not isinstance(pose, list) or len(pose) not in (2, 3):
        return None
    if not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in pose
    ):
        return None
    return (float(pose[0]), float(pose[1]), float(pose[2]) if len(pose) == 3 else None)


__all__ = ["Ros1Driver", "StartupError"]
