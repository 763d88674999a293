"""``eva ros1-sim``: the simulator published as a ROS 1 TurtleBot3 Waffle Pi.

One rospy node owns a :class:`~sim_backend.simulation.Simulation` and advances it in
0.05 s steps, ``--speed`` times real time, publishing ``/clock`` (and setting
``/use_sim_time``, so every node started after it runs on simulated time):

* tf ``map -> odom -> base_footprint`` (the localisation estimate and the odometry, as
  amcl and the base driver do), latched ``/map``, ``/odom``, ``/scan`` (5 Hz),
  ``/amcl_pose`` (the particle filter's estimate and covariance, with each scan);
* the ``move_base`` action server (``move_base_msgs/MoveBaseAction``) on the simulator's
  navigation; a new goal preempts the running one, a cancel ends it PREEMPTED, a failed
  one ends ABORTED with the simulator's reason as its text;
* ``/cmd_vel`` drives the body while no move_base goal runs (a 0.5 s dead-man, as the
  TurtleBot3's base);
* ``/camera/rgb/image_raw`` and ``/camera/ir/image_raw`` (rgb8, 2 Hz, only while someone
  subscribes), ``/eva/gas_level`` (Float32, 2 Hz), ``/battery_state`` (1 Hz);
* the world's dock as the parameter ``/eva/dock``; the battery charges while the body
  stands on it (the dock's contacts, a physical fact of the simulation).

Ground truth goes only to ``--truth`` (``sim_truth.json``), rewritten every wall second.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import queue
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

from eva_missions.arg_types import output_file, seed, time_factor
from sim_backend.main import DEFAULT_WORLD

PROG = "eva ros1-sim"
STEP_S = 0.05
CAMERA_PERIOD_S = 0.5
FEEDBACK_PERIOD_S = 0.2
TRUTH_WALL_PERIOD_S = 1.0
NODE_NAME = "eva_sim"
DOCK_PARAM = "/eva/dock"
DOCK_CONTACT_M = 0.2  # the body this near the dock stands on its contacts (its guides
# centre a robot that arrives within the navigation tolerance): the battery charges


def add_ros1_sim_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default=str(DEFAULT_WORLD), help="world file or folder")
    parser.add_argument(
        "--speed",
        type=time_factor(50.0),
        default=1.0,
        help="times real time (simulated time is published on /clock)",
    )
    parser.add_argument("--seed", type=seed, default=0, help="random seed")
    parser.add_argument(
        "--truth",
        type=output_file,
        default=None,
        help="write ground truth JSON here (every second and at exit)",
    )


def run(args: argparse.Namespace) -> int:
    from eva_ros1.bridge import master_uri
    from eva_ros1.master import master_reachable
    from eva_ros1.rosenv import require_ros
    from sim_backend.world import WorldError, load_world

    try:
        world = load_world(args.world)
    except (WorldError, ValueError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    require_ros(PROG)
    uri = master_uri()
    if not master_reachable(uri, timeout_s=2.0):
        print(
            f"{PROG}: no ROS master answers at ROS_MASTER_URI={uri} (start roscore)",
            file=sys.stderr,
        )
        return 2
    from sim_backend.simulator import Simulation

    node = RosSimNode(Simulation(world, seed=args.seed), args.speed, args.truth, uri)
    return node.run()


class RosSimNode:
    """The node: callbacks enqueue; :meth:`run`'s loop owns the simulation."""

    def __init__(self, sim: Any, speed: float, truth: Path | None, uri: str) -> None:
        self.sim = sim
        self.speed = speed
        self.truth_path = truth
        self.uri = uri
        self.stop = threading.Event()
        self.inbox: queue.Queue[tuple[str, Any]] = queue.Queue()
        self.active: tuple[Any, str] | None = None  # (goal handle, simulation goal id)
        self._ids = 0
        self._last_camera = -math.inf
        self._last_feedback = -math.inf
        self._last_odom: tuple[float, float, float, float] | None = None

    # -- set-up ---------------------------------------------------------------------------
    def _start_ros(self) -> None:
        import actionlib
        import rosgraph
        import rospy
        import tf2_ros
        from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
        from move_base_msgs.msg import MoveBaseAction
        from nav_msgs.msg import OccupancyGrid, Odometry
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import BatteryState, Image, LaserScan
        from std_msgs.msg import Float32

        # Before init_node, so this node and all started later follow /clock.
        master = rosgraph.Master(f"/{NODE_NAME}")
        master.setParam("/use_sim_time", True)
        if self.sim.world.dock is not None:
            master.setParam(DOCK_PARAM, [float(v) for v in self.sim.world.dock])
        rospy.init_node(NODE_NAME, disable_signals=True)
        self.rospy = rospy
        pub = rospy.Publisher
        self.pubs = {
            "clock": pub("/clock", Clock, queue_size=10),
            "map": pub("/map", OccupancyGrid, queue_size=1, latch=True),
            "odom": pub("/odom", Odometry, queue_size=10),
            "scan": pub("/scan", LaserScan, queue_size=10),
            "amcl": pub("/amcl_pose", PoseWithCovarianceStamped, queue_size=10),
            "rgb": pub("/camera/rgb/image_raw", Image, queue_size=1),
            "ir": pub("/camera/ir/image_raw", Image, queue_size=1),
            "gas": pub("/eva/gas_level", Float32, queue_size=10),
            "battery": pub("/battery_state", BatteryState, queue_size=10),
        }
        self.tf = tf2_ros.TransformBroadcaster()
        self.cmd_sub = rospy.Subscriber(
            "/cmd_vel",
            Twist,
            lambda m: self.inbox.put(("cmd", (m.linear.x, m.angular.z))),
            queue_size=10,
        )
        self.server = actionlib.ActionServer(
            "move_base",
            MoveBaseAction,
            lambda gh: self.inbox.put(("goal", gh)),
            lambda gh: self.inbox.put(("cancel", gh)),
            auto_start=False,
        )
        self.server.start()
        self.pubs["map"].publish(self._map_msg())

    # -- loop -----------------------------------------------------------------------------
    def run(self) -> int:
        from eva_ros1.master import MasterWatch

        self._start_ros()
        watch = MasterWatch(self.uri, self.stop.set)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self.stop.set())
        watch.start()
        print(
            f"{PROG}: world '{self.sim.world.name}' at {self.speed:g}x real time on {self.uri}",
            file=sys.stderr,
            flush=True,
        )
        try:
            self._loop()
        finally:
            watch.stop()
            self._write_truth()
            self.rospy.signal_shutdown("eva ros1-sim stopped")
        if watch.lost:
            print(f"{PROG}: the ROS master at {self.uri} stopped answering", file=sys.stderr)
            return 1
        return 0

    def _loop(self) -> None:
        period = STEP_S / self.speed
        next_step = time.monotonic()
        next_truth = next_step
        while not self.stop.is_set():
            self._drain()
            self.sim.charging = self._on_dock()
            self.sim.step(STEP_S)
            self._poll_goal()
            self._publish()
            now = time.monotonic()
            if now >= next_truth:
                self._write_truth()
                next_truth = now + TRUTH_WALL_PERIOD_S
            next_step += period
            delay = next_step - time.monotonic()
            if delay > 0:
                self.stop.wait(delay)
            elif delay < -1.0:  # fell behind: run on, don't try to catch up
                next_step = time.monotonic()

    def _on_dock(self) -> bool:
        """Physics: the body stands still on the dock's contacts (the true pose)."""
        dock = self.sim.world.dock
        if dock is None:
            return False
        x, y, _ = self.sim.body.pose
        still = abs(self.sim.body.state.v) < 1e-3 and abs(self.sim.body.state.w) < 1e-3
        return still and math.hypot(x - dock[0], y - dock[1]) <= DOCK_CONTACT_M

    # -- commands -------------------------------------------------------------------------
    def _drain(self) -> None:
        while True:
            try:
                kind, item = self.inbox.get_nowait()
            except queue.Empty:
                return
            if kind == "goal":
                self._on_goal(item)
            elif kind == "cancel":
                self._on_cancel(item)
            elif kind == "cmd" and self.active is None:
                if not self.sim.teleop_active:
                    self.sim.set_takeover(True)
                self.sim.teleop(*item)

    def _on_goal(self, handle: Any) -> None:
        from eva_ros1.convert import yaw_of

        goal = handle.get_goal()
        target = goal.target_pose
        if self.active is not None:  # move_base: a new goal preempts the running one
            old, sim_id = self.active
            self.sim.cancel_goal(sim_id)
            old.set_canceled(text="preempted by a newer goal")
            self.active = None
        handle.set_accepted()
        if target.header.frame_id.lstrip("/") not in ("map", ""):
            handle.set_aborted(text=f"goal frame '{target.header.frame_id}' is not 'map'")
            return
        p = target.pose
        self._ids += 1
        sim_id = f"move_base-{self._ids}"
        self.sim.set_takeover(False)
        reason = self.sim.send_goal(
            sim_id, "navigate", {"pose": [p.position.x, p.position.y, yaw_of(p.orientation)]}
        )
        if reason is not None:
            handle.set_aborted(text=str(reason))
            return
        self.active = (handle, sim_id)

    def _on_cancel(self, handle: Any) -> None:
        if self.active is not None and self.active[0].get_goal_id().id == handle.get_goal_id().id:
            self.sim.cancel_goal(self.active[1])
            self.active = None
            handle.set_canceled(text="canceled")
            return
        from actionlib_msgs.msg import GoalStatus

        if handle.get_goal_status().status in (
            GoalStatus.PENDING,
            GoalStatus.RECALLING,
            GoalStatus.PREEMPTING,
        ):
            handle.set_canceled(text="canceled")

    def _poll_goal(self) -> None:
        if self.active is None:
            return
        handle, sim_id = self.active
        goal = self.sim.goals[sim_id]
        if goal.status == "succeeded":
            handle.set_succeeded(text="goal reached")
        elif goal.status == "aborted":
            handle.set_aborted(text=str(goal.result.get("reason", "failed")))
        elif goal.status == "canceled":
            handle.set_canceled(text="canceled")
        else:
            if self.sim.t - self._last_feedback >= FEEDBACK_PERIOD_S - 1e-9:
                self._last_feedback = self.sim.t
                handle.publish_feedback(self._feedback())
            return
        self.active = None

    # -- publications ---------------------------------------------------------------------
    def _stamp(self) -> Any:
        return self.rospy.Time.from_sec(self.sim.t)

    def _publish(self) -> None:
        from rosgraph_msgs.msg import Clock

        stamp = self._stamp()
        self.pubs["clock"].publish(Clock(clock=stamp))
        for kind, message in self.sim.outbox:
            if kind == "odom":
                self._publish_odom(message, stamp)
            elif kind == "scan":
                self._publish_scan(message, stamp)
            elif kind == "gas":
                self.pubs["gas"].publish(float(message["level"]))
            elif kind == "battery":
                self._publish_battery(message, stamp)
        self.sim.outbox.clear()
        if self.sim.t - self._last_camera >= CAMERA_PERIOD_S - 1e-9:
            self._last_camera = self.sim.t
            self._publish_cameras(stamp)

    def _publish_odom(self, message: dict[str, Any], stamp: Any) -> None:
        from nav_msgs.msg import Odometry

        o = message["pose"]
        odom = Odometry()
        odom.header.stamp, odom.header.frame_id = stamp, "odom"
        odom.child_frame_id = "base_footprint"
        _set_pose(odom.pose.pose, o["x"], o["y"], o["yaw"])
        v, w = self._odom_twist(o["x"], o["y"], o["yaw"])
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = v, w
        self.pubs["odom"].publish(odom)
        ex, ey, eyaw = self.sim.estimated_pose
        tyaw = eyaw - o["yaw"]
        tx = ex - (math.cos(tyaw) * o["x"] - math.sin(tyaw) * o["y"])
        ty = ey - (math.sin(tyaw) * o["x"] + math.cos(tyaw) * o["y"])
        self.tf.sendTransform(
            [
                _transform(stamp, "map", "odom", tx, ty, tyaw),
                _transform(stamp, "odom", "base_footprint", o["x"], o["y"], o["yaw"]),
            ]
        )

    def _odom_twist(self, x: float, y: float, yaw: float) -> tuple[float, float]:
        """The twist as the encoders measure it: the odometry's last step over its
        duration (never the body's true velocity)."""
        last, self._last_odom = self._last_odom, (self.sim.t, x, y, yaw)
        if last is None or self.sim.t - last[0] <= 0:
            return 0.0, 0.0
        dt = self.sim.t - last[0]
        dx, dy = x - last[1], y - last[2]
        v = (dx * math.cos(last[3]) + dy * math.sin(last[3])) / dt
        return v, math.remainder(yaw - last[3], math.tau) / dt  # wrapped to [-pi, pi]

    def _publish_scan(self, message: dict[str, Any], stamp: Any) -> None:
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from sensor_msgs.msg import LaserScan

        from eva_ros1.convert import covariance6

        scan = LaserScan()
        scan.header.stamp, scan.header.frame_id = stamp, "base_scan"
        scan.angle_min, scan.angle_max = message["angle_min"], message["angle_max"]
        scan.angle_increment = message["angle_increment"]
        scan.scan_time = 0.2
        scan.range_min, scan.range_max = message["range_min"], message["range_max"]
        scan.ranges = [float(r) for r in message["ranges"]]
        self.pubs["scan"].publish(scan)
        amcl = PoseWithCovarianceStamped()
        amcl.header.stamp, amcl.header.frame_id = stamp, "map"
        _set_pose(amcl.pose.pose, *message["pose"])
        amcl.pose.covariance = covariance6(self.sim.pose_cov)
        self.pubs["amcl"].publish(amcl)

    def _publish_battery(self, message: dict[str, Any], stamp: Any) -> None:
        from sensor_msgs.msg import BatteryState

        msg = BatteryState()
        msg.header.stamp = stamp
        msg.percentage = float(message["level"])
        msg.present = True
        msg.power_supply_status = (
            BatteryState.POWER_SUPPLY_STATUS_CHARGING
            if message["charging"]
            else BatteryState.POWER_SUPPLY_STATUS_DISCHARGING
        )
        self.pubs["battery"].publish(msg)

    def _publish_cameras(self, stamp: Any) -> None:
        from sim_backend import camera

        sim, world = self.sim, self.sim.world
        if self.pubs["rgb"].get_num_connections() > 0:
            image = camera.render_rgb(world.grid, world.obstacles, sim.body.pose)
            self.pubs["rgb"].publish(_image_msg(image, stamp))
        if self.pubs["ir"].get_num_connections() > 0:
            image = camera.render_ir(world.grid, world.obstacles, sim.gas, sim.body.pose)
            self.pubs["ir"].publish(_image_msg(image, stamp))

    def _feedback(self) -> Any:
        from move_base_msgs.msg import MoveBaseFeedback

        feedback = MoveBaseFeedback()
        feedback.base_position.header.stamp = self._stamp()
        feedback.base_position.header.frame_id = "map"
        _set_pose(feedback.base_position.pose, *self.sim.estimated_pose)
        return feedback

    def _map_msg(self) -> Any:
        from nav_msgs.msg import OccupancyGrid

        from eva_ros1.convert import occupancy_data

        grid = self.sim.world.grid
        msg = OccupancyGrid()
        msg.header.stamp, msg.header.frame_id = self._stamp(), "map"
        msg.info.resolution = grid.resolution
        msg.info.width, msg.info.height = grid.width, grid.height
        msg.info.origin.position.x, msg.info.origin.position.y = grid.origin
        msg.info.origin.orientation.w = 1.0
        msg.data = occupancy_data(grid)
        return msg

    def _write_truth(self) -> None:
        if self.truth_path is None:
            return
        self.truth_path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.truth_path.with_name(self.truth_path.name + f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(self.sim.truth_record()))
        tmp.replace(self.truth_path)


def _set_pose(pose: Any, x: float, y: float, yaw: float) -> None:
    from eva_missions.geometry import quaternion_from_yaw

    pose.position.x, pose.position.y = float(x), float(y)
    o = pose.orientation
    o.x, o.y, o.z, o.w = quaternion_from_yaw(float(yaw))


def _transform(stamp: Any, parent: str, child: str, x: float, y: float, yaw: float) -> Any:
    from geometry_msgs.msg import TransformStamped

    from eva_missions.geometry import quaternion_from_yaw

    t = TransformStamped()
    t.header.stamp, t.header.frame_id, t.child_frame_id = stamp, parent, child
    t.transform.translation.x, t.transform.translation.y = float(x), float(y)
    r = t.transform.rotation
    r.x, r.y, r.z, r.w = quaternion_from_yaw(float(yaw))
    return t


def _image_msg(image: Any, stamp: Any) -> Any:
    from sensor_msgs.msg import Image

    msg = Image()
    msg.header.stamp, msg.header.frame_id = stamp, "camera_rgb_optical_frame"
    msg.height, msg.width = int(image.shape[0]), int(image.shape[1])
    msg.encoding, msg.step = "rgb8", int(image.shape[1]) * 3
    msg.data = image.tobytes()
    return msg


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    add_ros1_sim_arguments(parser)
    return run(parser.parse_args(argv))
