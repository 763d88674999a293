"""The simulation: world, robot body, sensors, localisation, navigation and activities.

Knows nothing of transport or trees. ``step(dt)`` advances time in fixed sub-steps;
what the outside may see is the estimated state (``snapshot``) and the messages queued
in ``outbox``; the ground truth stays in ``truth`` for ``sim_truth.json``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from eva_missions import protocol
from eva_missions.robot import WAFFLE_PI
from sim_backend.activities import ACTIVITIES, Activity, Progress
from sim_backend.battery import Battery
from sim_backend.gas import GasField
from sim_backend.geometry import Obstacle, rasterise
from sim_backend.lidar import Lidar
from sim_backend.localisation import ParticleFilter, relative_pose
from sim_backend.navigation import Navigator
from sim_backend.odometry import Odometry
from sim_backend.robot import Body
from sim_backend.scan_motion import ScanMotion
from sim_backend.world import World

STEP_S = 0.05  # physics and control step
SCAN_PERIOD_S = 0.2  # LiDAR at 5 Hz
POSE_PERIOD_S = 0.05  # pose at 20 Hz
GAS_PERIOD_S = 0.5  # robot detector at 2 Hz
SITE_PERIOD_S = 1.0  # mounted detectors at 1 Hz
TRUTH_PERIOD_S = 0.1
TELEOP_DEADMAN_S = 0.5
# An estimate that moves this much farther in one step than odometry did was wrong
# before it: the filter relocalised (a kidnap it found again at once). That counts as an
# episode of lost localisation, as the diverged flag does (docs/protocol.md).
RELOCALISED_M = 0.5
RESULT_RETENTION_S = 5.0  # results stay in snapshots this long; `result` serves them after


# Each period as a whole number of physics steps, worked out once (not on every step).
_EVERY = {
    period: max(1, round(period / STEP_S))
    for period in (SCAN_PERIOD_S, POSE_PERIOD_S, GAS_PERIOD_S, SITE_PERIOD_S, TRUTH_PERIOD_S)
}


@dataclass
class Goal:
    goal_id: str
    action: str
    activity: Activity
    status: str = protocol.ACCEPTED
    feedback: protocol.GoalFeedback = field(default_factory=lambda: protocol.GoalFeedback())
    result: protocol.GoalResult = field(default_factory=lambda: protocol.GoalResult())
    started: float = 0.0
    ended: float | None = None

    def record(self) -> protocol.GoalState:
        return {
            "action": self.action,
            "status": self.status,
            "feedback": self.feedback,
            "result": self.result,
        }


class Simulation:
    """One robot in its world. ``seed`` seeds its random streams (an int, or a sequence
    of ints: a fleet seeds robot ``i`` with ``[seed, i]``).

    In a fleet (``sim_backend.fleet``) the world outside this robot comes in through
    three hooks, all None alone: ``others()`` lists the other robots as obstacles (the
    LiDAR and the camera see them), ``body.blocked_by`` refuses a step into another
    robot, and ``gas`` is the fleet's one field (read as sensor ``gas_sensor``);
    ``site_detectors`` is False on every robot but the one that relays the platform's
    mounted detectors.
    """

    def __init__(
        self, world: World, seed: int | Sequence[int] = 0, gas: GasField | None = None
    ) -> None:
        self.world = world
        self.spec = WAFFLE_PI
        self.rng = np.random.default_rng(seed)
        self.t = 0.0
        self._steps = 0
        solid = rasterise(world.grid, world.obstacles, min_height=0.0)
        self.body = Body(world.start, solid, world.grid, world.obstacles, self.spec)
        self.lidar = Lidar(
            world.grid,
            world.obstacles,
            world.lidar,
            self.rng,
            wall_reflectivity=world.wall_reflectivity,
        )
        self.odometry = Odometry.from_spec(world.start, world.odometry, self.rng)
        self.localisation = ParticleFilter(world.grid, rng=self.rng, caster=self.lidar.caster)
        self.localisation.initialise(world.start)
        self._beam_times = self.lidar.beam_times()
        self._odom_at_scan: np.ndarray | None = None  # odometry when the last scan was stamped
        self._odom_at_estimate: np.ndarray | None = None  # odometry at the last estimate
        self.divergences = 0  # episodes of localisation.diverged so far
        self._lost = False
        self._navigator = Navigator(world.grid, self.spec)
        # The last scan's costmap update, until the navigator is next used (see settle).
        self._unsettled_scan: tuple[Any, ...] | None = None
        self.gas = gas if gas is not None else GasField(world.gas_leaks, self.rng)
        self.gas_sensor = "robot"
        self.site_detectors = True
        self.others: Callable[[], list[Obstacle]] | None = None
        self.battery = Battery(level=world.battery)
        self.charging = False
        self.goals: dict[str, Goal] = {}
        self.motion_goal: str | None = None
        self.teleop_active = False
        self._teleop_cmd = (0.0, 0.0)
        self._teleop_at = -math.inf
        self.last_gas: float | None = None
        self.last_gas_t: float | None = None
        x, y, yaw = world.start
        self.estimated_pose = (float(x), float(y), float(yaw))
        self.pose_cov = np.diag([1e-4, 1e-4, 1e-4])
        self.outbox: list[tuple[str, dict[str, Any]]] = []
        self.truth: list[list[float]] = []
        self.scan_listeners: list[Any] = []  # callables(pose, scan_msg, pose_std, angular_speed)
        self._record_truth()

    # -- commands from outside --------------------------------------------------------
    def send_goal(self, goal_id: str, action: str, goal: dict[str, Any]) -> str | None:
        """Accept or reject a goal; a motion goal preempts the running one."""
        cls = ACTIVITIES.get(action)
        if cls is None:
            return f"unknown action '{action}'"
        if goal_id in self.goals:
            return "duplicate goal id"
        activity = cls(goal)
        if self.motion_goal is not None:
            self._finish(self.goals[self.motion_goal], protocol.ABORTED, {"reason": "preempted"})
        reason = activity.start(self)
        if reason is not None:
            return reason
        self.goals[goal_id] = Goal(goal_id, action, activity, protocol.EXECUTING, started=self.t)
        self.motion_goal = goal_id
        return None

    def cancel_goal(self, goal_id: str) -> bool:
        goal = self.goals.get(goal_id)
        if goal is None or goal.status in protocol.TERMINAL_STATES:
            return False
        goal.activity.cancel(self)
        self._finish(goal, protocol.CANCELED, {"reason": "canceled"})
        return True

    def teleop(self, linear: float, angular: float) -> None:
        self._teleop_cmd = (float(linear), float(angular))
        self._teleop_at = self.t

    def set_takeover(self, active: bool) -> None:
        self.teleop_active = bool(active)
        if active and self.motion_goal is not None:
            self.cancel_goal(self.motion_goal)

    def kidnap(self, pose: tuple[float, float, float]) -> None:
        """Move the true robot without telling localisation (tests of recovery)."""
        self.body.teleport(pose)

    @property
    def navigator(self) -> Navigator:
        """The navigator, its costmap holding every scan taken so far."""
        if self._unsettled_scan is not None:
            self.settle()
        return self._navigator

    @property
    def planned_path(self) -> np.ndarray | None:
        """The navigator's current path (None when it has none). Read without
        :meth:`settle`: a scan changes the costmap, and the path only when the
        navigator next steps."""
        return self._navigator.path

    def settle(self) -> None:
        """Put the last scan into the navigator's costmap now.

        A scan's costmap update waits until the navigator is next used or this is
        called: nothing else reads the costmap, so the results are the same either way.
        It lets a lockstep server answer ``srv/step`` first and update the costmap
        while the executive ticks (``eva_backend.server``)."""
        scan, self._unsettled_scan = self._unsettled_scan, None
        if scan is not None:
            self._navigator.update_scan(*scan)

    # -- time ---------------------------------------------------------------------------
    def step(self, duration: float) -> None:
        """Advance by ``duration`` seconds in fixed sub-steps."""
        n = max(1, round(duration / STEP_S))
        for _ in range(n):
            self._substep(STEP_S)

    def substep(self) -> None:
        """One physics step of ``STEP_S`` (a fleet interleaves its robots' steps)."""
        self._substep(STEP_S)

    def _substep(self, dt: float) -> None:
        prev_true = self.body.pose
        v, w = self._command(dt)
        self.body.step(v, w, dt)
        self.t = round(self.t + dt, 6)
        self._steps += 1
        odom = self.odometry.update(prev_true, self.body.pose)
        self.battery.update(dt, self.body.state.v, self.body.state.w, self.charging)
        scan = motion = None
        if self._due(SCAN_PERIOD_S):
            scan = self._scan()
            motion = self._scan_motion(odom)
        self._localise(odom, scan, motion)
        if scan is not None:
            self._on_scan(scan, motion)
        if self._due(POSE_PERIOD_S):
            self.outbox.append(("pose", self._pose_message()))
            self.outbox.append(("odom", self.odometry.to_message(self.t)))
        if self._due(GAS_PERIOD_S):
            x, y, _ = self.body.pose
            self.last_gas = round(float(self.gas.read(x, y, self.t, self.gas_sensor)), 3)
            self.last_gas_t = self.t
            self.outbox.append(
                (
                    "gas",
                    {
                        "t": self.t,
                        "level": self.last_gas,
                        "x": self.estimated_pose[0],
                        "y": self.estimated_pose[1],
                    },
                )
            )
        if self._due(SITE_PERIOD_S):
            if self.site_detectors:
                self._site_detectors()
            self.outbox.append(
                (
                    "battery",
                    {"t": self.t, "level": round(self.battery.level, 4), "charging": self.charging},
                )
            )
        if self._due(TRUTH_PERIOD_S):
            self._record_truth()

    def _due(self, period: float) -> bool:
        return self._steps % _EVERY[period] == 0

    def _command(self, dt: float) -> tuple[float, float]:
        if self.teleop_active:
            fresh = self.t - self._teleop_at <= TELEOP_DEADMAN_S
            return self._teleop_cmd if fresh else (0.0, 0.0)
        if self.motion_goal is None:
            return (0.0, 0.0)
        goal = self.goals[self.motion_goal]
        progress: Progress = goal.activity.step(self, dt)
        goal.feedback = progress.feedback
        if progress.status in protocol.TERMINAL_STATES:
            self._finish(goal, progress.status, progress.result)
            return (0.0, 0.0)
        return progress.cmd

    def _finish(self, goal: Goal, status: str, result: protocol.GoalResult) -> None:
        goal.status = status
        goal.result = result
        goal.ended = self.t
        if self.motion_goal == goal.goal_id:
            self.motion_goal = None
        self.outbox.append(("result", {"goal_id": goal.goal_id, **goal.record()}))

    def _scan(self) -> dict[str, Any]:
        # The twist distorts the scan of a rotating LiDAR (LidarConfig.sweep).
        if self.others is not None:  # the other robots of a fleet, where they are now
            self.lidar.set_obstacles(self.visible_obstacles())
        ranges = self.lidar.scan(self.body.pose, (self.body.state.v, self.body.state.w))
        return {
            "t": self.t,
            "angle_min": float(self.lidar.angle_min),
            "angle_max": float(
                self.lidar.angle_min + self.lidar.angle_increment * (len(ranges) - 1)
            ),
            "angle_increment": float(self.lidar.angle_increment),
            "range_min": float(self.lidar.config.range_min),
            "range_max": float(self.lidar.config.range_max),
            "ranges": ranges,
        }

    def _localise(
        self, odom: np.ndarray, scan: dict[str, Any] | None, motion: ScanMotion | None
    ) -> None:
        if scan is None:
            self.localisation.update(odom, None, 0.0, 0.0, 0.0)
        else:
            self.localisation.update(
                odom,
                scan["ranges"],
                scan["angle_min"],
                scan["angle_increment"],
                scan["range_max"],
                motion,
            )
        pose, cov = self.localisation.estimate()
        before = self.estimated_pose
        self.estimated_pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        self.pose_cov = cov
        lost = self.localisation.diverged
        jumped = self._relocalised(before, odom)
        if (lost and not self._lost) or (jumped and not lost):
            self.divergences += 1  # every episode, also one between two state reads
        self._lost = lost

    def _relocalised(self, before: tuple[float, float, float], odom: np.ndarray) -> bool:
        """Whether the estimate jumped by more than RELOCALISED_M beyond odometry's motion
        since the last step."""
        previous, self._odom_at_estimate = self._odom_at_estimate, odom
        if previous is None:
            return False
        moved = math.dist(previous[:2], odom[:2])
        return math.dist(before[:2], self.estimated_pose[:2]) - moved > RELOCALISED_M

    def _scan_motion(self, odom: np.ndarray) -> ScanMotion | None:
        """The scan's timing and the twist odometry measured over the last scan period
        (the robot's own view of how it moved while the head turned), for de-skewing."""
        previous, self._odom_at_scan = self._odom_at_scan, odom
        if self._beam_times is None or previous is None:
            return None
        dx, dy, dyaw = relative_pose(tuple(previous), tuple(odom))
        forward = math.copysign(math.hypot(dx, dy), dx)  # negative when reversing
        return ScanMotion(self._beam_times, forward / SCAN_PERIOD_S, dyaw / SCAN_PERIOD_S)

    @property
    def lost(self) -> bool:
        """``localisation.diverged`` as the last filter step read it: only a filter step
        changes it, and the flag is not cheap to evaluate again."""
        return self._lost

    def _on_scan(self, scan: dict[str, Any], motion: ScanMotion | None) -> None:
        pose = self.estimated_pose
        args = (scan["ranges"], scan["angle_min"], scan["angle_increment"], scan["range_max"])
        self.settle()  # an idle robot's navigator is not used between scans
        self._unsettled_scan = (pose, *args, motion)
        std = self.pose_std
        for listener in self.scan_listeners:
            listener(pose, scan, std, abs(self.body.state.w))
        # ranges stay a numpy array here; the server converts them only for subscribers
        self.outbox.append(
            (
                "scan",
                {
                    **scan,
                    "pose": list(pose),
                    "pose_std": std,
                    "angular_speed": abs(self.body.state.w),
                },
            )
        )

    def _site_detectors(self) -> None:
        for detector in self.world.gas_detectors:
            level = detector.read(self.gas, self.t)
            if level is not None:
                self.outbox.append(
                    (
                        f"site:{detector.id}",
                        {
                            "t": self.t,
                            "id": detector.id,
                            "position": list(detector.position),
                            "level": round(float(level), 3),
                        },
                    )
                )

    def _record_truth(self) -> None:
        x, y, yaw = self.body.pose
        self.truth.append([round(self.t, 3), round(x, 4), round(y, 4), round(yaw, 4)])

    def visible_obstacles(self) -> list[Obstacle]:
        """The world's obstacles and, in a fleet, the other robots as they stand now."""
        if self.others is None:
            return self.world.obstacles
        return [*self.world.obstacles, *self.others()]

    # -- what the outside sees -----------------------------------------------------------
    @property
    def pose_std(self) -> float:
        return float(math.sqrt(max(self.pose_cov[0, 0], self.pose_cov[1, 1])))

    def _pose_message(self) -> dict[str, Any]:
        x, y, yaw = self.estimated_pose
        return {
            "t": self.t,
            "x": round(x, 4),
            "y": round(y, 4),
            "yaw": round(yaw, 4),
            "cov": [round(float(c), 6) for c in self.pose_cov.ravel()],
        }

    def snapshot(self) -> dict[str, Any]:
        return {
            "t": self.t,
            "pose": self._pose_message(),
            "velocity": {
                "linear": round(self.body.state.v, 4),
                "angular": round(self.body.state.w, 4),
            },
            "battery": round(self.battery.level, 4),
            "charging": self.charging,
            "gas": self.last_gas,
            "gas_t": self.last_gas_t,
            "teleop": self.teleop_active,
            "localisation": {
                "spread": round(float(self.localisation.spread()), 4),
                "diverged": self.lost,
            },
            "goals": {gid: g.record() for gid, g in self.goals.items() if self._recent(g)},
        }

    def _recent(self, goal: Goal) -> bool:
        """Snapshots carry running goals and those that ended in the last few seconds."""
        return goal.ended is None or self.t - goal.ended <= RESULT_RETENTION_S

    def truth_record(self) -> dict[str, Any]:
        return {
            "world": self.world.name,
            "trajectory": self.truth,
            "final_pose": [round(v, 4) for v in self.body.pose],
            "collisions": self.body.collisions,
            "distance_m": round(self.body.distance, 4),
            "sim_time_s": self.t,
            "obstacles": [
                {
                    "shape": o.shape,
                    "center": list(o.center),
                    "size": list(o.size),
                    "radius": o.radius,
                    "yaw": o.yaw,
                    "height": o.height,
                }
                for o in self.world.obstacles
            ],
            "gas_leaks": [
                {"center": list(leak.center), "spread": leak.spread}
                for leak in self.world.gas_leaks
            ],
        }
